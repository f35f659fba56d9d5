//! The matches as given: finite, distinct, and the duplicates robust estimation merges.

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::Point;
use crate::geometry::linalg::PointArray;

/// The points are usable: as many of each, at least `min_points`, finite, and (unless robust
/// estimation sorts them out, `duplicates_allowed`) no position twice in an image.
pub(super) fn check_points(
    initial: &[Point],
    desired: &[Point],
    duplicates_allowed: bool,
    min_points: usize,
) -> Result<()> {
    if initial.len() != desired.len() {
        return Err(GeometryError::invalid(
            "points",
            "every point needs an initial and a desired position",
        ));
    }
    if initial.len() < min_points {
        return Err(GeometryError::invalid(
            "points",
            format!(
                "at least {min_points} matched points are needed, got {}",
                initial.len()
            ),
        ));
    }
    for (i, (a, b)) in initial.iter().zip(desired).enumerate() {
        if !(a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite()) {
            return Err(GeometryError::invalid(
                format!("points[{i}]"),
                "coordinates must be finite numbers",
            ));
        }
    }
    if duplicates_allowed {
        return Ok(());
    }
    let mut order: PointArray<usize> = (0..desired.len()).collect();
    for (set, name) in [(desired, "desired"), (initial, "initial")] {
        order.sort_by(|&a, &b| {
            set[a]
                .x
                .total_cmp(&set[b].x)
                .then(set[a].y.total_cmp(&set[b].y))
        });
        for w in order.windows(2) {
            if same_position(&set[w[0]], &set[w[1]]) {
                let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
                return Err(GeometryError::degenerate(
                    "points",
                    format!("points[{a}] and points[{b}] have the same {name} position: remove the duplicate"),
                ));
            }
        }
    }
    Ok(())
}

/// Two positions that are one, to rounding.
pub(super) fn same_position(a: &Point, b: &Point) -> bool {
    (a - b).norm() <= 1e-9 * (1.0 + a.norm())
}

/// For each match, the earlier match it repeats exactly (both positions), if any: a
/// detector such as SIFT gives one keypoint per dominant orientation at one position,
/// and both find the same partner.
pub(super) fn duplicates(initial: &[Point], desired: &[Point]) -> Vec<Option<usize>> {
    let n = desired.len();
    let mut order: Vec<usize> = (0..n).collect();
    let key = |j: usize| [desired[j].x, desired[j].y, initial[j].x, initial[j].y];
    order.sort_by(|&a, &b| {
        let (ka, kb) = (key(a), key(b));
        ka.iter()
            .zip(&kb)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(a.cmp(&b))
    });
    let mut copy_of = vec![None; n];
    for w in order.windows(2) {
        let (a, b) = (w[0], w[1]);
        if same_position(&desired[a], &desired[b]) && same_position(&initial[a], &initial[b]) {
            copy_of[b] = Some(copy_of[a].unwrap_or(a));
        }
    }
    copy_of
}

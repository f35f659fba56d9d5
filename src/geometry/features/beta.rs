//! Stages 4–5: the collineation path of G0, the epipole of the trajectories, and βᵢ
//! (docs/MATH.md item 5, in place of eq. (26)).

use super::input::{FeatureInput, Plane, Source};
use super::reference::Reference;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::{dehomogenize, transfer_error, Point};
use crate::geometry::linalg::{Mat3, PointArray, Vec3};
use crate::geometry::path::collineation::Motion;
use crate::geometry::path::collineation::{CollineationPath, SelectionHints};

/// The transfer error under which a point lies on a given G0's plane (px).
const ON_GIVEN_PLANE_PX: f64 = 2.0;

/// Stage 4: the collineation path of G0, its decomposition settled by the points on Π
/// (the three of a virtual plane, else the inliers) and the data's epipole.
pub(super) fn plan_path(
    input: &FeatureInput<'_>,
    reference: &Reference,
    inliers: &[bool],
    desired_h: &[Vec3],
) -> Result<CollineationPath> {
    let kept: Vec<usize> = (0..desired_h.len().min(inliers.len()))
        .filter(|&i| inliers[i])
        .collect();
    // The points on Π decide which decompositions have them in front: a virtual plane's
    // three; with a given G0 and an epipole, the points G0 itself transfers (the others
    // lie off its plane, which may be virtual); else every inlier.
    let on_plane: PointArray<Vec3> = match reference.plane {
        Plane::Virtual(p) => p.iter().map(|&i| desired_h[i]).collect(),
        Plane::Given if reference.epipole.is_some() => kept
            .iter()
            .filter(|&&i| {
                // A line's desired points have no initial match: only the points tell.
                match (input.desired.get(i), input.initial.get(i)) {
                    (Some(d), Some(x0)) => {
                        transfer_error(reference.g0.matrix(), d, x0) <= ON_GIVEN_PLANE_PX
                    }
                    _ => false,
                }
            })
            .map(|&i| desired_h[i])
            .collect(),
        _ => kept.iter().map(|&i| desired_h[i]).collect(),
    };
    // Every inlier with its initial match, for the sign of G0's scale (cheirality).
    let matched: (PointArray<Vec3>, PointArray<Vec3>) = kept
        .iter()
        .filter_map(|&i| {
            let x0 = input.initial.get(i)?;
            Some((desired_h[i], Vec3::new(x0.x, x0.y, 1.0)))
        })
        .unzip();
    // `normal_hint` is the target's plane: a virtual plane through three points has
    // another normal, and the data's epipole decides alone.
    let normal = match reference.plane {
        Plane::Virtual(_) if reference.epipole.is_some() => None,
        _ => input.normal_hint,
    };
    let hints = SelectionHints {
        normal,
        epipole: reference.epipole.map(|(e, _)| e),
        desired_points: &on_plane,
        matched: (&matched.0, &matched.1),
        fundamental: reference.fundamental,
    };
    CollineationPath::plan(
        &reference.g0,
        input.motion,
        input.k,
        &hints,
        input.tolerance,
    )
}

/// Stage 5: the epipole the trajectories use: none for a rotation, else the data's, else
/// the decomposition's.
pub(super) fn trajectory_epipole(
    path: &CollineationPath,
    data: Option<(Vec3, Source)>,
) -> (Option<Vec3>, Option<Source>) {
    if matches!(path.motion(), Motion::Rotation | Motion::None) {
        (None, None)
    } else if let Some((e, s)) = data {
        (Some(e), Some(s))
    } else {
        (
            path.epipole(),
            path.epipole().map(|_| Source::Decomposition),
        )
    }
}

/// Stage 6: βᵢ from the point of x0ᵢ's epipolar line l = e0 × G(0)x*ᵢ nearest to x0ᵢ,
/// where G(0)x*ᵢ + βᵢe0 must project (docs/MATH.md, "β and the image trajectories"), and
/// the residual of each point at t = 0, its distance to that line in pixels. Without an
/// epipole (a plane, a rotation) βᵢ = 0 and the residual is the transfer error.
pub(super) fn fit_beta(
    g_init: &Mat3,
    epipole: Option<Vec3>,
    desired_h: &[Vec3],
    initial: &[Point],
) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = desired_h.len();
    let mut beta = Vec::with_capacity(n);
    let mut residual_px = Vec::with_capacity(n);
    for (x_star, x0) in desired_h.iter().zip(initial) {
        let x0h = Vec3::new(x0.x, x0.y, 1.0);
        let gx = g_init * x_star;
        let b = match epipole {
            Some(e) => beta_on_line(&gx, &e, &x0h),
            None => 0.0,
        };
        let h = gx + epipole.map_or(Vec3::zeros(), |e| e * b);
        let r = dehomogenize(&h).map_or(f64::INFINITY, |p| (p - x0).norm());
        if !r.is_finite() {
            return Err(GeometryError::degenerate(
                "points",
                "a point maps to infinity at t = 0: G0 does not fit the points",
            ));
        }
        beta.push(b);
        residual_px.push(r);
    }
    Ok((beta, residual_px))
}

/// β with a + βe ∝ m, m the foot of x0 on the line through a and e (geometric, not the
/// algebraic least squares of (a + βe) × x0, which weighs the point by |a + βe| and pulls
/// β toward 0 when e is far); 0 when the line or m is undetermined.
pub(super) fn beta_on_line(a: &Vec3, e: &Vec3, x0: &Vec3) -> f64 {
    let line = e.cross(a);
    let ll = line.x * line.x + line.y * line.y;
    let m = if ll > 0.0 {
        let s = line.dot(x0) / ll;
        Vec3::new(x0.x - s * line.x, x0.y - s * line.y, 1.0)
    } else {
        *x0
    };
    // m × (a + βe) = 0: two vectors along one direction, β by their ratio.
    let (ma, me) = (m.cross(a), m.cross(e));
    let mm = me.norm_squared();
    if mm > 0.0 && mm.is_finite() {
        -ma.dot(&me) / mm
    } else {
        0.0
    }
}

//! Matched image lines, and the homography of points and lines together
//! (docs/MATH.md, "Lines"): a line transfers by the inverse transpose, l0 ∝ G⁻ᵀ l*, so
//! each point x* of the desired line maps onto the initial one, l0ᵀ G x* = 0 — two
//! equations linear in G per line, as per point.

use super::homography::sampson_terms;
use super::least_squares::{least_squares, Numeric, Stopping};
use super::linear::{
    dehomogenize, mat_of, null_vector, Gram9, KroneckerGram, Normalization, Point, Vec9, DEGENERATE,
};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{Mat3, PointArray, Vec3};

/// Two image points closer than this (px) do not define a line.
pub const MIN_LINE_POINT_DISTANCE_PX: f64 = 1e-6;

/// A line seen in both images, each time by two distinct points on it (the ends of a
/// detected segment, say). The points need not correspond between the images: only
/// the lines do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineMatch {
    initial: [Point; 2],
    desired: [Point; 2],
}

impl LineMatch {
    /// The match, refused when a point is not finite or the two points of an image
    /// coincide; `index` names it in the error.
    pub fn new(initial: [Point; 2], desired: [Point; 2], index: usize) -> Result<Self> {
        for (pair, name) in [(&initial, "initial"), (&desired, "desired")] {
            if !pair.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
                return Err(GeometryError::invalid(
                    format!("lines[{index}].{name}"),
                    "coordinates must be finite numbers",
                ));
            }
            if (pair[0] - pair[1]).norm() < MIN_LINE_POINT_DISTANCE_PX {
                return Err(GeometryError::degenerate(
                    format!("lines[{index}].{name}"),
                    "its two points coincide and do not define a line: give two distinct \
                     points of the line (the ends of the segment)",
                ));
            }
        }
        Ok(Self { initial, desired })
    }

    /// Every line of `given` ((initial, desired) points each), checked by [`LineMatch::new`].
    pub fn all(given: &[([Point; 2], [Point; 2])]) -> Result<Vec<Self>> {
        given
            .iter()
            .enumerate()
            .map(|(j, &(initial, desired))| Self::new(initial, desired, j))
            .collect()
    }

    /// The two points of the initial image.
    pub fn initial(&self) -> &[Point; 2] {
        &self.initial
    }

    /// The two points of the desired image.
    pub fn desired(&self) -> &[Point; 2] {
        &self.desired
    }

    /// l0, the initial line, unit normal (a² + b² = 1: l·x is a distance in pixels).
    pub fn initial_line(&self) -> Vec3 {
        line_through(&self.initial[0], &self.initial[1])
    }

    /// l*, the desired line, unit normal.
    pub fn desired_line(&self) -> Vec3 {
        line_through(&self.desired[0], &self.desired[1])
    }
}

/// The line through two points, scaled to a unit normal (zero for coincident points).
pub fn line_through(p: &Point, q: &Point) -> Vec3 {
    unit_normal(Vec3::new(p.x, p.y, 1.0).cross(&Vec3::new(q.x, q.y, 1.0)))
}

/// A homogeneous line scaled to a unit normal (a² + b² = 1), unchanged when it has none.
pub fn unit_normal(l: Vec3) -> Vec3 {
    // Pixel-scale lines: the squares stay far from overflow, and sqrt is cheaper.
    let n = (l.x * l.x + l.y * l.y).sqrt();
    if n > 0.0 {
        l / n
    } else {
        l
    }
}

/// Signed distance (px) of a point to a line of unit normal.
fn distance(l: &Vec3, p: &Point) -> f64 {
    l.x * p.x + l.y * p.y + l.z
}

/// The four residuals of a line under G (px): the distances of the initial points to
/// the transferred desired line G⁻ᵀ l*, and of the desired points to the transferred
/// initial line Gᵀ l0. Infinite when G is singular.
pub fn line_residuals(g: &Mat3, line: &LineMatch) -> [f64; 4] {
    match g.try_inverse() {
        Some(g_inv) => residuals_with(g, &g_inv, line),
        None => [f64::INFINITY; 4],
    }
}

/// [`line_residuals`] with G⁻¹ known.
fn residuals_with(g: &Mat3, g_inv: &Mat3, line: &LineMatch) -> [f64; 4] {
    let to_initial = unit_normal(g_inv.transpose() * line.desired_line());
    let to_desired = unit_normal(g.transpose() * line.initial_line());
    [
        distance(&to_initial, &line.initial[0]),
        distance(&to_initial, &line.initial[1]),
        distance(&to_desired, &line.desired[0]),
        distance(&to_desired, &line.desired[1]),
    ]
}

/// The largest of a line's four residuals under G (px).
pub fn line_error(g: &Mat3, line: &LineMatch) -> f64 {
    largest(&line_residuals(g, line))
}

/// [`line_error`] of every line, G inverted once: infinite for each when G is singular.
pub fn line_errors<'a>(g: &Mat3, lines: &'a [LineMatch]) -> impl Iterator<Item = f64> + 'a {
    let (g, g_inv) = (*g, g.try_inverse());
    lines.iter().map(move |line| match &g_inv {
        Some(g_inv) => largest(&residuals_with(&g, g_inv, line)),
        None => f64::INFINITY,
    })
}

fn largest(residuals: &[f64; 4]) -> f64 {
    residuals.iter().fold(0.0, |m: f64, r| m.max(r.abs()))
}

/// Hartley's normalization of each image over all its points, the lines' included: the
/// coordinates both the DLT and its refinement work in.
fn normalizations(
    desired: &[Point],
    initial: &[Point],
    lines: &[LineMatch],
) -> (Normalization, Normalization) {
    (
        Normalization::of(desired.iter().chain(lines.iter().flat_map(|l| &l.desired))),
        Normalization::of(initial.iter().chain(lines.iter().flat_map(|l| &l.initial))),
    )
}

/// Normalized DLT of the homography of points and lines together, ≥ 4 features: per
/// point the rows of x0 × G x* = 0, per line l0ᵀ G x* = 0 at its two desired points,
/// in Hartley-normalized coordinates of all the points of each image.
pub fn features_dlt(desired: &[Point], initial: &[Point], lines: &[LineMatch]) -> Result<Mat3> {
    let features = desired.len() + lines.len();
    if features < 4 {
        return Err(GeometryError::invalid(
            "lines",
            format!("at least 4 features (points and lines) are needed, got {features}"),
        ));
    }
    let (nd, ni) = normalizations(desired, initial, lines);
    let mut points = KroneckerGram::new();
    for (d, i) in desired.iter().zip(initial) {
        points.add_point(&nd.apply(d), &ni.apply(i));
    }
    let mut ata = Gram9::new();
    for line in lines {
        let l = unit_normal(
            ni.apply(&line.initial[0])
                .cross(&ni.apply(&line.initial[1])),
        );
        for d in &line.desired {
            let x = nd.apply(d);
            // l0ᵀ H x = Σ lᵢ Hᵢⱼ xⱼ, H row-major.
            ata.add(&std::array::from_fn(|k| l[k / 3] * x[k % 3]));
        }
    }
    let (h, conditioning) = null_vector(&(points.matrix() + ata.matrix()));
    if conditioning < DEGENERATE {
        return Err(degenerate(desired, lines));
    }
    let g = ni.t_inv * mat_of(&h) * nd.t;
    if g.iter().all(|v| v.is_finite()) && g.determinant() != 0.0 {
        Ok(g)
    } else {
        Err(degenerate(desired, lines))
    }
}

/// Why points and lines do not determine a homography, naming the configuration found:
/// 2 points and 2 lines alone, or three lines through one point (in the desired image).
fn degenerate(desired: &[Point], lines: &[LineMatch]) -> GeometryError {
    if desired.len() == 2 && lines.len() == 2 {
        // Homologies with the axis through the points and the centre where the lines
        // meet fix all four: a one-parameter family of G0.
        return GeometryError::degenerate(
            "lines",
            "2 points and 2 lines never determine a homography (every homology whose axis \
             joins the points and whose centre is where the lines meet keeps all four): add \
             a point or a line",
        );
    }
    let ls: Vec<Vec3> = lines.iter().map(LineMatch::desired_line).collect();
    let scale = desired
        .iter()
        .chain(lines.iter().flat_map(|l| &l.desired))
        .fold(1.0_f64, |m, p| m.max(p.norm()));
    for a in 0..ls.len() {
        for b in a + 1..ls.len() {
            for c in b + 1..ls.len() {
                // Three lines meet in one point when their determinant vanishes.
                let det = ls[a].dot(&ls[b].cross(&ls[c]));
                if det.abs() <= 1e-9 * scale {
                    return GeometryError::degenerate(
                        "lines",
                        format!(
                            "lines[{a}], lines[{b}] and lines[{c}] meet in one point (or are \
                             parallel): with so few features they do not determine G0; add \
                             a point or a line in general position"
                        ),
                    );
                }
            }
        }
    }
    GeometryError::degenerate(
        "lines",
        "the points and lines do not determine a homography: no three lines may meet in \
         one point, no three points may lie on one line, and no line may pass through two \
         of the points when there are only four features; add one in general position",
    )
}

/// The homography of points and lines: [`features_dlt`], then Levenberg–Marquardt on
/// the geometric errors in pixels — per point its Sampson residual (both images), per
/// line the four distances of [`line_residuals`] — over the nine entries of G in
/// normalized coordinates (unit norm kept).
pub fn estimate_homography_with_lines(
    desired: &[Point],
    initial: &[Point],
    lines: &[LineMatch],
) -> Result<Mat3> {
    let g = features_dlt(desired, initial, lines)?;
    Ok(refine_with_lines(&g, desired, initial, lines))
}

/// The Levenberg–Marquardt refinement of [`estimate_homography_with_lines`], from `g`
/// (kept when the refinement fails): from the DLT, or from the homography of a plane's
/// points, which its lines only move by their noise.
pub fn refine_with_lines(
    g: &Mat3,
    desired: &[Point],
    initial: &[Point],
    lines: &[LineMatch],
) -> Mat3 {
    let g = *g;
    let (nd, ni) = normalizations(desired, initial, lines);
    let h = ni.t * g * nd.t_inv;
    let h = h / h.norm();
    let pixels = |h: &Mat3| ni.t_inv * h * nd.t;
    let g_inv = g.try_inverse();
    let weights: Vec<[f64; 4]> = lines
        .iter()
        .map(|l| line_weights(&g, g_inv.as_ref(), l))
        .collect();
    let residuals = |h: &Mat3, out: &mut PointArray<f64>| {
        out.clear();
        let g = pixels(h);
        for (d, i) in desired.iter().zip(initial) {
            let (e, [a, b, c]) = sampson_terms(&g, d, i);
            // r = L⁻¹ ε with JJᵀ = L Lᵀ: Σ r² is the Sampson error.
            let la = a.sqrt();
            let lc = (c - b * b / a).sqrt();
            let r1 = e[0] / la;
            out.extend([r1, (e[1] - b / la * r1) / lc]);
        }
        let Some(g_inv) = g.try_inverse() else {
            out.push(f64::INFINITY);
            return;
        };
        for (line, w) in lines.iter().zip(&weights) {
            let r = residuals_with(&g, &g_inv, line);
            out.extend(r.iter().zip(w).map(|(r, w)| r * w));
        }
    };
    let moved = |h: &Mat3, p: &Vec9| {
        let c = h + mat_of(p);
        Some(c / c.norm())
    };
    // From a DLT or the points' homography a few steps settle it; more only chase the
    // rounding of exact data.
    let stop = Stopping {
        iterations: 10,
        tries: 4,
        min_gain: 1e-8,
    };
    let (h, cost) = least_squares(
        h,
        stop,
        Numeric::<Mat3, 9>::CentralDifferences(1e-7),
        moved,
        residuals,
    );
    let refined = pixels(&h);
    if cost.is_finite() && refined.iter().all(|v| v.is_finite()) && refined.determinant() != 0.0 {
        refined
    } else {
        g
    }
}

/// The weights of a line's four distances ([`line_residuals`]' order) that put them on
/// the scale of the points' Sampson residuals, all given points with one σ: a distance
/// of a point p to a line transferred from the other image carries p's noise and the
/// line's there, m² ((1 − s)² + s²) σ² for the line through the transfers a, b of its two
/// points, s p's place along a → b and m the transfer's magnification |b − a| / their
/// distance. So w = 1/√(1 + m² ((1 − s)² + s²)), from `g` (and its inverse), fixed while
/// it is refined.
fn line_weights(g: &Mat3, g_inv: Option<&Mat3>, line: &LineMatch) -> [f64; 4] {
    // Where the transfer does not give it: a point's noise and as much from the line.
    const UNKNOWN_WEIGHT: f64 = std::f64::consts::FRAC_1_SQRT_2;
    let across = |h: &Mat3, from: &[Point; 2], at: &[Point; 2]| -> [f64; 2] {
        let to = |p: &Point| dehomogenize(&(h * Vec3::new(p.x, p.y, 1.0)));
        let (Some(a), Some(b)) = (to(&from[0]), to(&from[1])) else {
            return [UNKNOWN_WEIGHT; 2];
        };
        let ab = b - a;
        let m2 = ab.norm_squared() / (from[1] - from[0]).norm_squared();
        at.map(|p| {
            let s = (p - a).dot(&ab) / ab.norm_squared();
            let w = 1.0 / (1.0 + m2 * ((1.0 - s).powi(2) + s * s)).sqrt();
            if w.is_finite() && w > 0.0 {
                w
            } else {
                UNKNOWN_WEIGHT
            }
        })
    };
    let Some(g_inv) = g_inv else {
        return [UNKNOWN_WEIGHT; 4];
    };
    let [w0, w1] = across(g, &line.desired, &line.initial);
    let [w2, w3] = across(g_inv, &line.initial, &line.desired);
    [w0, w1, w2, w3]
}

/// Samples of 4 features tried by [`robust_features`] at most: every sample when there
/// are no more (12 features), else this many drawn.
const MAX_FEATURE_SAMPLES: usize = 500;

/// MSAC over points and lines together, for targets with too few points for the points'
/// loop: 4-feature samples by [`features_dlt`], each scored by Σ min(e², τ²) with e the
/// transfer error of a point or [`line_error`] of a line; the best sample's inliers,
/// refit, then judged once more. Returns the point and line masks.
pub fn robust_features(
    desired: &[Point],
    initial: &[Point],
    lines: &[LineMatch],
    threshold_px: f64,
    deadline: crate::geometry::deadline::Deadline,
) -> Result<(Vec<bool>, Vec<bool>)> {
    use super::linear::transfer_error;
    let (n, m) = (desired.len(), lines.len());
    let total = n + m;
    let errors = |g: &Mat3| -> Vec<f64> {
        let points = desired
            .iter()
            .zip(initial)
            .map(|(d, i)| transfer_error(g, d, i));
        points.chain(line_errors(g, lines)).collect()
    };
    let score = |e: &[f64]| -> f64 {
        e.iter()
            .map(|v| (v * v).min(threshold_px * threshold_px))
            .sum()
    };
    let fit = |chosen: &[usize]| {
        let (mut d, mut i, mut l) = (Vec::new(), Vec::new(), Vec::new());
        for &f in chosen {
            if f < n {
                d.push(desired[f]);
                i.push(initial[f]);
            } else {
                l.push(lines[f - n]);
            }
        }
        (d, i, l)
    };
    let mut samples: Vec<[usize; 4]> = Vec::new();
    if total <= 12 {
        for a in 0..total {
            for b in a + 1..total {
                for c in b + 1..total {
                    for d in c + 1..total {
                        samples.push([a, b, c, d]);
                    }
                }
            }
        }
    } else {
        let mut rng = super::consensus::SampleRng::new(0x5EED_11E5);
        let mut out = Vec::with_capacity(4);
        for _ in 0..MAX_FEATURE_SAMPLES {
            rng.sample(total, 4, &mut out);
            samples.push([out[0], out[1], out[2], out[3]]);
        }
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for sample in &samples {
        deadline.check()?;
        let (d, i, l) = fit(sample);
        let Ok(g) = features_dlt(&d, &i, &l) else {
            continue;
        };
        let e = errors(&g);
        let s = score(&e);
        if best.as_ref().is_none_or(|b| s < b.0) {
            best = Some((s, e));
        }
    }
    let Some((_, e)) = best else {
        return Err(degenerate(desired, lines));
    };
    let chosen: Vec<usize> = (0..total).filter(|&f| e[f] <= threshold_px).collect();
    let (d, i, l) = fit(&chosen);
    let e = match estimate_homography_with_lines(&d, &i, &l) {
        Ok(g) => errors(&g),
        Err(_) => e,
    };
    let mask: Vec<bool> = e.iter().map(|&v| v <= threshold_px).collect();
    if mask.iter().filter(|&&k| k).count() < 4 {
        return Err(GeometryError::degenerate(
            "lines",
            format!(
                "robust estimation kept fewer than 4 features within {threshold_px} px: too \
                 few agree on one homography"
            ),
        ));
    }
    Ok((mask[..n].to_vec(), mask[n..].to_vec()))
}

#[cfg(test)]
mod tests {
    use super::{line_weights, LineMatch, Mat3, Point};

    /// The factor 1 + m² ((1 − s)² + s²) at a few places, under the identity and under a
    /// scaling by 2 (m = 2 one way, ½ the other).
    #[test]
    fn a_distance_weighs_as_its_point_and_the_transferred_line_there() {
        let (a, b) = (Point::new(0.0, 0.0), Point::new(100.0, 0.0));
        let at = |s: f64| Point::new(100.0 * s, 3.0);
        let w = |m2: f64, s: f64| 1.0 / (1.0 + m2 * ((1.0 - s) * (1.0 - s) + s * s)).sqrt();
        // The same two points in both images: the line's noise at them is a point's.
        let same = LineMatch::new([a, b], [a, b], 0).unwrap();
        let identity = Mat3::identity();
        for got in line_weights(&identity, Some(&identity), &same) {
            assert!((got - w(1.0, 0.0)).abs() < 1e-15, "{got}");
        }
        // Initial points at 0.2 and 0.85 of the desired ones, and the reverse, far out.
        let line = LineMatch::new([at(0.2), at(0.85)], [a, b], 0).unwrap();
        let got = line_weights(&identity, Some(&identity), &line);
        let beyond = |s: f64| (s - 0.2) / 0.65;
        let want = [
            w(1.0, 0.2),
            w(1.0, 0.85),
            w(1.0, beyond(0.0)),
            w(1.0, beyond(1.0)),
        ];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?} against {want:?}");
        }
        // The initial image twice the desired one: its line is twice as noisy there.
        let twice = Mat3::new(2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0);
        let half = twice.try_inverse().unwrap();
        let scaled = LineMatch::new([a * 2.0, b * 2.0], [a, b], 0).unwrap();
        let got = line_weights(&twice, Some(&half), &scaled);
        let want = [w(4.0, 0.0), w(4.0, 1.0), w(0.25, 0.0), w(0.25, 1.0)];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?} against {want:?}");
        }
    }
}

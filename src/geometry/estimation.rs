//! Estimation from matched points (docs/MATH.md, "Estimating from matched points"):
//! normalized DLT (Hartley) and Levenberg–Marquardt refinement of the homography,
//! the normalized 8-point fundamental matrix with rank 2 enforced, the homography of a
//! virtual plane through three points given the epipole, and MSAC.
//!
//! Points are pixel coordinates; `desired` are x*ᵢ, `initial` are x0ᵢ, and every
//! homography maps desired to initial: x0 ∝ G x*.

use nalgebra::{SMatrix, SVector, SymmetricEigen, Vector2};

use super::deadline::Deadline;
use super::error::{GeometryError, Result};
use super::{all_finite, Mat3, PointArray, Vec3};

pub type Point = Vector2<f64>;
type Mat9 = SMatrix<f64, 9, 9>;
type Vec9 = SVector<f64, 9>;

/// Hartley's normalization: centroid to the origin, mean distance √2.
#[derive(Debug, Clone, Copy)]
pub struct Normalization {
    pub t: Mat3,
    pub t_inv: Mat3,
}

impl Normalization {
    pub fn of<'a>(points: impl Iterator<Item = &'a Point> + Clone) -> Self {
        let n = points.clone().count().max(1) as f64;
        let c = points.clone().fold(Point::zeros(), |a, p| a + p) / n;
        let d = points.map(|p| (p - c).norm()).sum::<f64>() / n;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        let t = Mat3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0);
        let t_inv = Mat3::new(1.0 / s, 0.0, c.x, 0.0, 1.0 / s, c.y, 0.0, 0.0, 1.0);
        Self { t, t_inv }
    }

    #[inline]
    pub fn apply(&self, p: &Point) -> Vec3 {
        self.t * Vec3::new(p.x, p.y, 1.0)
    }
}

/// The projection of a homogeneous point, or `None` at infinity.
#[inline]
pub fn dehomogenize(h: &Vec3) -> Option<Point> {
    let p = Point::new(h.x / h.z, h.y / h.z);
    (p.x.is_finite() && p.y.is_finite()).then_some(p)
}

/// Distance in pixels between π(G x*) and x0 (infinite when G x* is at infinity).
pub fn transfer_error(g: &Mat3, desired: &Point, initial: &Point) -> f64 {
    dehomogenize(&(g * Vec3::new(desired.x, desired.y, 1.0)))
        .map_or(f64::INFINITY, |p| (p - initial).norm())
}

/// The unit null vector of a 9 × 9 normal matrix AᵀA and the conditioning of its null
/// space: √(λ₂/λ_max), small when the null space has dimension > 1.
fn null_vector(ata: &Mat9) -> (Vec9, f64) {
    let eig = SymmetricEigen::new(*ata);
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let max = eig.eigenvalues[order[8]].max(f64::MIN_POSITIVE);
    let second = eig.eigenvalues[order[1]].max(0.0);
    (
        eig.eigenvectors.column(order[0]).into_owned(),
        (second / max).sqrt(),
    )
}

fn add_row(ata: &mut Mat9, row: &Vec9) {
    *ata += row * row.transpose();
}

fn mat_of(v: &Vec9) -> Mat3 {
    Mat3::from_row_slice(v.as_slice())
}

/// Hartley-normalize both point sets; yields the normalizations and the normalized
/// homogeneous pairs (x*ᵢ, x0ᵢ).
fn normalized_pairs<'a>(
    desired: &'a [Point],
    initial: &'a [Point],
) -> (
    Normalization,
    Normalization,
    impl Iterator<Item = (Vec3, Vec3)> + 'a,
) {
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let pairs = desired
        .iter()
        .zip(initial)
        .map(move |(d, i)| (nd.apply(d), ni.apply(i)));
    (nd, ni, pairs)
}

/// Conditioning below which a linear system counts as degenerate.
pub const DEGENERATE: f64 = 1e-7;

/// Normalized DLT of the homography (Hartley & Zisserman, Alg. 4.2), ≥ 4 points.
pub fn homography_dlt(desired: &[Point], initial: &[Point]) -> Result<Mat3> {
    if desired.len() < 4 {
        return Err(GeometryError::invalid(
            "points",
            "at least 4 matched points are needed for a homography",
        ));
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let mut ata = Mat9::zeros();
    for (x, y) in pairs {
        let (u, v) = (y.x, y.y);
        add_row(
            &mut ata,
            &Vec9::from_column_slice(&[0.0, 0.0, 0.0, -x.x, -x.y, -1.0, v * x.x, v * x.y, v]),
        );
        add_row(
            &mut ata,
            &Vec9::from_column_slice(&[x.x, x.y, 1.0, 0.0, 0.0, 0.0, -u * x.x, -u * x.y, -u]),
        );
    }
    let (h, conditioning) = null_vector(&ata);
    if conditioning < DEGENERATE {
        return Err(GeometryError::degenerate(
            "points",
            "the points do not determine a homography: three or more of them are collinear \
             (or all lie on a line) in one of the images",
        ));
    }
    let g = ni.t_inv * mat_of(&h) * nd.t;
    finite_or(g, "the homography estimate is not finite")
}

fn finite_or(g: Mat3, message: &str) -> Result<Mat3> {
    if all_finite(&g) && g.determinant() != 0.0 {
        Ok(g)
    } else {
        Err(GeometryError::degenerate("points", message))
    }
}

/// Levenberg–Marquardt refinement of Σ‖x0ᵢ − π(G x*ᵢ)‖² over the nine entries of G
/// (in normalized coordinates, unit norm kept), at most `iterations` steps.
pub fn refine_homography(
    g: &Mat3,
    desired: &[Point],
    initial: &[Point],
    iterations: usize,
) -> Mat3 {
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let xs: PointArray<Vec3> = desired.iter().map(|p| nd.apply(p)).collect();
    let ys: PointArray<Vec3> = initial.iter().map(|p| ni.apply(p)).collect();
    let mut h = ni.t * g * nd.t_inv;
    h /= h.norm();
    let cost = |h: &Mat3| -> f64 {
        xs.iter()
            .zip(&ys)
            .map(|(x, y)| {
                let w = h * x;
                (w.x / w.z - y.x).powi(2) + (w.y / w.z - y.y).powi(2)
            })
            .sum()
    };
    let mut current = cost(&h);
    let mut mu = 1e-3;
    // Normalized units are ~√2 per mean point spread: an RMS error of 1e-12 there is far
    // below any pixel that matters, so the fit is done.
    let floor = 1e-24 * xs.len() as f64;
    for _ in 0..iterations {
        if current.is_nan() || current <= floor {
            break;
        }
        let mut jtj = Mat9::zeros();
        let mut jtr = Vec9::zeros();
        for (x, y) in xs.iter().zip(&ys) {
            let w = h * x;
            let iz = 1.0 / w.z;
            let (px, py) = (w.x * iz, w.y * iz);
            let mut jx = Vec9::zeros();
            let mut jy = Vec9::zeros();
            for c in 0..3 {
                jx[c] = x[c] * iz;
                jx[6 + c] = -px * x[c] * iz;
                jy[3 + c] = x[c] * iz;
                jy[6 + c] = -py * x[c] * iz;
            }
            jtj += jx * jx.transpose() + jy * jy.transpose();
            jtr += jx * (px - y.x) + jy * (py - y.y);
        }
        let mut improved = false;
        for _ in 0..10 {
            let Some(step) = damped_step(&jtj, &jtr, mu) else {
                mu *= 10.0;
                continue;
            };
            let mut candidate = h + mat_of(&step);
            candidate /= candidate.norm();
            let c = cost(&candidate);
            if c < current {
                let gain = current - c;
                h = candidate;
                current = c;
                mu = (mu * 0.3).max(1e-12);
                improved = gain > 1e-10 * current;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    ni.t_inv * h * nd.t
}

/// DLT, refinement on the transfer error (cheap, a good start), then on the Sampson
/// error in both images.
pub fn estimate_homography(desired: &[Point], initial: &[Point]) -> Result<Mat3> {
    let g = homography_dlt(desired, initial)?;
    let g = refine_homography(&g, desired, initial, 30);
    finite_or(
        refine_homography_sampson(&g, desired, initial, SAMPSON_PASSES),
        "the refined homography is not finite",
    )
}

/// Passes of the reweighted DLT on the Sampson error.
const SAMPSON_PASSES: usize = 3;

/// The homography refined on the noise of both images: Σ εᵢᵀ(JᵢJᵢᵀ)⁻¹εᵢ, the Sampson
/// error (Hartley & Zisserman eq. 4.13, the first-order form of the gold standard of
/// Alg. 4.3), by reweighted DLT: ε = (x0 × G x*)₁,₂ is linear in G, so with the weights
/// (JJᵀ)⁻¹ of the previous pass each pass is one 9 × 9 eigenproblem. Kept only if it
/// lowers the Sampson error (in pixels) of the start.
pub fn refine_homography_sampson(
    g: &Mat3,
    desired: &[Point],
    initial: &[Point],
    passes: usize,
) -> Mat3 {
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    // Pixels per normalized unit in each image: J in pixels weighs the images alike.
    let (sd, si) = (1.0 / nd.t[(0, 0)], 1.0 / ni.t[(0, 0)]);
    let cost = |g: &Mat3| -> f64 {
        desired
            .iter()
            .zip(initial)
            .map(|(d, i)| homography_sampson_squared(g, d, i))
            .sum()
    };
    let mut best = (*g, cost(g));
    let mut h = ni.t * g * nd.t_inv;
    // An exact fit (1e-12 px RMS) has nothing left to weigh.
    let floor = 1e-24 * desired.len() as f64;
    for _ in 0..passes {
        if best.1.is_nan() || best.1 <= floor {
            break;
        }
        let mut ata = Mat9::zeros();
        for (d, i) in desired.iter().zip(initial) {
            let (x, y) = (nd.apply(d), ni.apply(i));
            let (u, v) = (y.x, y.y);
            let w = h.row(2).dot(&x.transpose());
            // ∂ε/∂(x*, y*) · sd and ∂ε/∂(u, v) · si: J per pixel of each image.
            let j = [
                [
                    (v * h.m31 - h.m21) / sd,
                    (v * h.m32 - h.m22) / sd,
                    0.0,
                    w / si,
                ],
                [
                    (h.m11 - u * h.m31) / sd,
                    (h.m12 - u * h.m32) / sd,
                    -w / si,
                    0.0,
                ],
            ];
            let dot = |a: &[f64; 4], b: &[f64; 4]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
            let (a, b, c) = (dot(&j[0], &j[0]), dot(&j[0], &j[1]), dot(&j[1], &j[1]));
            let det = a * c - b * b;
            if det.is_nan() || det <= 0.0 {
                continue;
            }
            // (JJᵀ)⁻¹ = [c −b; −b a]/det.
            let r1 = Vec9::from_column_slice(&[
                0.0,
                0.0,
                0.0,
                -x.x,
                -x.y,
                -x.z,
                v * x.x,
                v * x.y,
                v * x.z,
            ]);
            let r2 = Vec9::from_column_slice(&[
                x.x,
                x.y,
                x.z,
                0.0,
                0.0,
                0.0,
                -u * x.x,
                -u * x.y,
                -u * x.z,
            ]);
            ata += (r1 * r1.transpose() * c - (r1 * r2.transpose() + r2 * r1.transpose()) * b
                + r2 * r2.transpose() * a)
                / det;
        }
        let (next, _) = null_vector(&ata);
        h = mat_of(&next);
        let candidate = ni.t_inv * h * nd.t;
        let c = cost(&candidate);
        if !(c.is_finite() && c < best.1) {
            break;
        }
        let settled = best.1 - c <= 1e-9 * best.1;
        best = (candidate, c);
        if settled {
            break;
        }
    }
    best.0
}

/// Normalized 8-point fundamental matrix with rank 2 enforced (x0ᵀ F x* = 0), ≥ 8 points.
pub fn fundamental_8point(desired: &[Point], initial: &[Point]) -> Result<Mat3> {
    determined(fundamental_8point_conditioned(desired, initial)?)
}

/// An F with the conditioning of its 8-point system, refused where the points do not
/// determine it.
pub fn determined((f, conditioning): (Mat3, f64)) -> Result<Mat3> {
    if conditioning < DEGENERATE {
        return Err(GeometryError::degenerate(
            "points",
            "the points do not determine a fundamental matrix (they are nearly coplanar, or the camera \
             only rotated): give `epipole`, or raise `coplanar_tolerance_px` to treat the target as planar",
        ));
    }
    Ok(f)
}

/// Levenberg–Marquardt iterations of an estimated fundamental matrix.
pub const F_ITERATIONS: usize = 15;

/// F fitted to the matches, whatever their configuration: the 8-point estimate refined
/// on its Sampson errors ([`refine_fundamental`]), with the 8-point system's
/// conditioning (small where the points do not determine F).
pub fn fit_fundamental(desired: &[Point], initial: &[Point]) -> Result<(Mat3, f64)> {
    let (f, conditioning) = fundamental_8point_conditioned(desired, initial)?;
    Ok((
        refine_fundamental(&f, desired, initial, F_ITERATIONS),
        conditioning,
    ))
}

/// [`fit_fundamental`], refused where the points do not determine F.
pub fn estimate_fundamental(desired: &[Point], initial: &[Point]) -> Result<Mat3> {
    determined(fit_fundamental(desired, initial)?)
}

/// [`fundamental_8point`] and the conditioning of its null space (small when the points
/// do not determine F), whatever it is: the coplanarity test fits F to planar points too.
pub fn fundamental_8point_conditioned(desired: &[Point], initial: &[Point]) -> Result<(Mat3, f64)> {
    if desired.len() < 8 {
        return Err(GeometryError::invalid(
            "points",
            "a non-coplanar target without an epipole needs at least 8 matched points (fundamental matrix)",
        ));
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let mut ata = Mat9::zeros();
    for (x, y) in pairs {
        add_row(
            &mut ata,
            &Vec9::from_column_slice(&[
                y.x * x.x,
                y.x * x.y,
                y.x,
                y.y * x.x,
                y.y * x.y,
                y.y,
                x.x,
                x.y,
                1.0,
            ]),
        );
    }
    let (f, conditioning) = null_vector(&ata);
    let svd = mat_of(&f).svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v)) => (u, v),
        _ => {
            return Err(GeometryError::degenerate(
                "points",
                "the SVD of the fundamental matrix failed",
            ))
        }
    };
    let mut s = svd.singular_values;
    let min = s.imin();
    s[min] = 0.0;
    let rank2 = u * Mat3::from_diagonal(&s) * v_t;
    let f = ni.t.transpose() * rank2 * nd.t;
    if all_finite(&f) {
        Ok((f / f.norm(), conditioning))
    } else {
        Err(GeometryError::degenerate(
            "points",
            "the fundamental matrix estimate is not finite",
        ))
    }
}

/// The Levenberg–Marquardt step of normal equations JᵀJ, Jᵀr damped by `mu` (scaled by
/// the diagonal), or `None` when the damped matrix is not positive definite.
fn damped_step(jtj: &Mat9, jtr: &Vec9, mu: f64) -> Option<Vec9> {
    let mut a = *jtj;
    for d in 0..9 {
        a[(d, d)] += mu * (jtj[(d, d)] + 1e-12);
    }
    a.cholesky().map(|c| c.solve(&(-jtr)))
}

/// The rank-2 matrix nearest to `f` (its smallest singular value set to zero), unit norm.
fn rank2(f: &Mat3) -> Option<Mat3> {
    let svd = f.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut s = svd.singular_values;
    let min = s.imin();
    s[min] = 0.0;
    let r = u * Mat3::from_diagonal(&s) * v_t;
    let n = r.norm();
    (n > 0.0 && all_finite(&r)).then(|| r / n)
}

/// Levenberg–Marquardt on Σ rᵢ² over a state moved by N-vectors (`moved(state, p)`,
/// `None` where the move leaves the model), the Jacobian by central differences of step
/// `h`; at most `iterations` steps. Returns the state and its cost.
fn least_squares<S: Copy, const N: usize>(
    start: S,
    iterations: usize,
    h: f64,
    moved: impl Fn(&S, &SVector<f64, N>) -> Option<S>,
    residuals: impl Fn(&S, &mut PointArray<f64>),
) -> (S, f64) {
    let cost = |r: &PointArray<f64>| r.iter().map(|v| v * v).sum::<f64>();
    let (mut state, mut r) = (start, PointArray::new());
    let (mut plus, mut minus) = (PointArray::new(), PointArray::new());
    residuals(&state, &mut r);
    let mut current = cost(&r);
    let mut mu = 1e-3;
    for _ in 0..iterations {
        if !current.is_finite() || current <= 1e-24 * r.len() as f64 {
            break;
        }
        let mut columns: [PointArray<f64>; N] = std::array::from_fn(|_| PointArray::new());
        for (c, column) in columns.iter_mut().enumerate() {
            let mut p = SVector::<f64, N>::zeros();
            p[c] = h;
            let (Some(a), Some(b)) = (moved(&state, &p), moved(&state, &(-p))) else {
                return (state, current);
            };
            residuals(&a, &mut plus);
            residuals(&b, &mut minus);
            column.extend(plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * h)));
        }
        let mut jtj = SMatrix::<f64, N, N>::zeros();
        let mut jtr = SVector::<f64, N>::zeros();
        for i in 0..r.len() {
            let j = SVector::<f64, N>::from_fn(|c, _| columns[c][i]);
            jtj += j * j.transpose();
            jtr += j * r[i];
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj;
            for d in 0..N {
                a[(d, d)] += mu * (jtj[(d, d)] + 1e-12);
            }
            let step = a.cholesky().map(|c| c.solve(&(-jtr)));
            let Some(candidate) = step.and_then(|p| moved(&state, &p)) else {
                mu *= 10.0;
                continue;
            };
            residuals(&candidate, &mut plus);
            let c = cost(&plus);
            if c < current {
                let gain = current - c;
                (state, current) = (candidate, c);
                std::mem::swap(&mut r, &mut plus);
                mu = (mu * 0.3).max(1e-12);
                improved = gain > 1e-12 * current;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (state, current)
}

/// The Sampson residuals of every match to the F a state stands for.
fn sampson_residuals<'a>(
    desired: &'a [Point],
    initial: &'a [Point],
) -> impl Fn(&Mat3, &mut PointArray<f64>) + 'a {
    move |f, out| {
        out.clear();
        out.extend(
            desired
                .iter()
                .zip(initial)
                .map(|(d, i)| sampson_residual(f, d, i)),
        );
    }
}

/// F refined by Levenberg–Marquardt on the Sampson errors of the matches (the
/// first-order form of the gold standard, Hartley & Zisserman §11.4.3), each step
/// projected back to rank 2. The 8-point estimate minimizes an algebraic error, which
/// weighs the matches unevenly; the Sampson error is in pixels.
pub fn refine_fundamental(
    f: &Mat3,
    desired: &[Point],
    initial: &[Point],
    iterations: usize,
) -> Mat3 {
    // Steps are taken on F in Hartley-normalized coordinates, where its entries are of one
    // size; the residuals are the Sampson distances in pixels of the pixel F.
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let to_pixels = |g: &Mat3| ni.t.transpose() * g * nd.t;
    let sampson = sampson_residuals(desired, initial);
    let start = ni.t_inv.transpose() * f * nd.t_inv;
    let (g, _) = least_squares::<Mat3, 9>(
        start / start.norm(),
        iterations,
        1e-6,
        |g, p| rank2(&(g + mat_of(p))),
        |g, out| sampson(&to_pixels(g), out),
    );
    let f = to_pixels(&g);
    f / f.norm()
}

/// F refined as a calibrated camera's: F = K⁻ᵀ [t]× R K⁻¹ with R a rotation and t a unit
/// vector (5 degrees of freedom instead of 7), by Levenberg–Marquardt on the same Sampson
/// errors in pixels, started from the essential matrix nearest to Kᵀ F K. The four
/// (R, t) an essential matrix decomposes into give one F up to sign, so any of them
/// starts the refinement. `None` when Kᵀ F K has no SVD.
pub fn refine_essential(
    f: &Mat3,
    k: &Mat3,
    k_inv: &Mat3,
    desired: &[Point],
    initial: &[Point],
    iterations: usize,
) -> Option<Mat3> {
    use super::rotation::{exp_so3, skew};
    let svd = (k.transpose() * f * k).svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    // The smallest singular value last: then U's third column is t.
    let s = svd.singular_values;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let mut u = Mat3::from_columns(&order.map(|o| u.column(o)));
    let mut v_t = Mat3::from_rows(&order.map(|o| v_t.row(o)));
    if u.determinant() < 0.0 {
        u.set_column(2, &(-u.column(2)));
    }
    if v_t.determinant() < 0.0 {
        v_t.set_row(2, &(-v_t.row(2)));
    }
    let w = Mat3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let start: (Mat3, Vec3) = (u * w * v_t, u.column(2).into_owned());
    let fundamental = |(r, t): &(Mat3, Vec3)| k_inv.transpose() * skew(t) * r * k_inv;
    let sampson = sampson_residuals(desired, initial);
    // A step: R ← exp([ω]) R, t ← (t + δ₁ b₁ + δ₂ b₂)/‖…‖ with b₁, b₂ ⟂ t.
    let moved = |(r, t): &(Mat3, Vec3), p: &SVector<f64, 5>| {
        let b1 = t.cross(&if t.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        });
        let b1 = b1 / b1.norm();
        let b2 = t.cross(&b1);
        let t = t + b1 * p[3] + b2 * p[4];
        Some((exp_so3(&Vec3::new(p[0], p[1], p[2])) * r, t / t.norm()))
    };
    let (pose, cost) = least_squares(start, iterations, 1e-7, moved, |pose, out| {
        sampson(&fundamental(pose), out)
    });
    let f = fundamental(&pose);
    (cost.is_finite() && all_finite(&f)).then(|| f / f.norm())
}

/// A match moved onto the epipolar geometry of F (x0ᵀ F x* = 0) by the smallest step in
/// the 4-D space of (x*, x0): the Sampson correction (Hartley & Zisserman, eq. 12.6),
/// repeated so that the constraint holds to rounding.
pub fn onto_epipolar(f: &Mat3, desired: &Point, initial: &Point) -> (Point, Point) {
    let (mut d, mut i) = (*desired, *initial);
    for _ in 0..3 {
        let x = Vec3::new(d.x, d.y, 1.0);
        let y = Vec3::new(i.x, i.y, 1.0);
        let (fx, fty) = (f * x, f.transpose() * y);
        let den = fx.x * fx.x + fx.y * fx.y + fty.x * fty.x + fty.y * fty.y;
        if den.is_nan() || den <= 0.0 {
            break;
        }
        let s = y.dot(&fx) / den;
        d -= Point::new(fty.x, fty.y) * s;
        i -= Point::new(fx.x, fx.y) * s;
    }
    (d, i)
}

/// The homography of the plane through the three matches `plane` that the epipolar
/// geometry F holds exactly: G = [e0]× F + e0 vᵀ, for which F ∝ [e0]× G (Hartley &
/// Zisserman, result 13.6; docs/MATH.md, "Estimating from matched points"). The three
/// matches are first moved onto F (their ML positions given F), which makes each give
/// one exact equation vᵀx* = −(x0 × A x*)·(x0 × e0)/‖x0 × e0‖², A = [e0]× F: so the
/// rotation and translation G decomposes into are those of F, not of three noisy points.
pub fn plane_homography_of_fundamental(
    f: &Mat3,
    desired: &[Point],
    initial: &[Point],
    plane: [usize; 3],
) -> Result<Mat3> {
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let degenerate = || {
        GeometryError::degenerate(
            "plane_points",
            "the three plane points do not determine a plane with the epipolar geometry \
             (they are collinear, or one lies at the epipole)",
        )
    };
    // F in normalized coordinates, where [e0]× F is of one scale.
    let fh = ni.t_inv.transpose() * f * nd.t_inv;
    let e = epipole_of(&fh).ok_or_else(degenerate)?;
    let a = super::rotation::skew(&e) * fh;
    let mut rows = Mat3::zeros();
    let mut rhs = Vec3::zeros();
    for (r, &j) in plane.iter().enumerate() {
        let (d, i) = onto_epipolar(f, &desired[j], &initial[j]);
        let (x, y) = (nd.apply(&d), ni.apply(&i));
        let c = y.cross(&e);
        let cc = c.norm_squared();
        if cc.is_nan() || cc <= 1e-24 {
            return Err(degenerate());
        }
        rows.set_row(r, &(x / x.norm()).transpose());
        rhs[r] = -y.cross(&(a * x)).dot(&c) / cc / x.norm();
    }
    let norms: f64 = (0..3).map(|r| rows.row(r).norm()).product();
    let det = rows.determinant().abs();
    if det.is_nan() || det <= DEGENERATE * norms {
        return Err(degenerate());
    }
    let v = rows.lu().solve(&rhs).ok_or_else(degenerate)?;
    finite_or(
        ni.t_inv * (a + e * v.transpose()) * nd.t,
        "the virtual-plane homography is not finite",
    )
}

/// The Sampson error of a homography, ε = (x0 × G x*)₁,₂ over its first-order spread in
/// both images: ε ᵀ(J Jᵀ)⁻¹ ε ≈ the squared geometric distance of the match to the model
/// in the 4-D space of (x*, x0) (Hartley & Zisserman, eq. 4.13). Squared pixels.
pub fn homography_sampson_squared(g: &Mat3, desired: &Point, initial: &Point) -> f64 {
    let h = g * Vec3::new(desired.x, desired.y, 1.0);
    let (u, v) = (initial.x, initial.y);
    let e = [v * h.z - h.y, h.x - u * h.z];
    // ∂ε/∂(x*, y*, u, v).
    let j = [
        [v * g.m31 - g.m21, v * g.m32 - g.m22, 0.0, h.z],
        [g.m11 - u * g.m31, g.m12 - u * g.m32, -h.z, 0.0],
    ];
    let dot = |a: &[f64; 4], b: &[f64; 4]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (a, b, c) = (dot(&j[0], &j[0]), dot(&j[0], &j[1]), dot(&j[1], &j[1]));
    let det = a * c - b * b;
    if det.is_nan() || det <= 0.0 {
        return f64::INFINITY;
    }
    (c * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det
}

/// The epipole in the initial image: the left null vector of F (e0ᵀF = 0).
pub fn epipole_of(f: &Mat3) -> Option<Vec3> {
    let svd = f.svd(true, false);
    let u = svd.u?;
    let i = svd.singular_values.imin();
    let e: Vec3 = u.column(i).into_owned();
    Some(if e.z < 0.0 { -e } else { e })
}

/// The Sampson distance of a correspondence to F, in pixels.
pub fn sampson_distance(f: &Mat3, desired: &Point, initial: &Point) -> f64 {
    sampson_residual(f, desired, initial).abs()
}

/// The signed Sampson distance x0ᵀ F x* / ‖(Fx*)₁,₂, (Fᵀx0)₁,₂‖ (px), infinite where
/// F vanishes on the match: the residual the refinements of F minimize.
fn sampson_residual(f: &Mat3, desired: &Point, initial: &Point) -> f64 {
    let x = Vec3::new(desired.x, desired.y, 1.0);
    let y = Vec3::new(initial.x, initial.y, 1.0);
    let (fx, fty) = (f * x, f.transpose() * y);
    let d = fx.x * fx.x + fx.y * fx.y + fty.x * fty.x + fty.y * fty.y;
    if d > 0.0 {
        y.dot(&fx) / d.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The homography of the plane through the three points `plane`, given the epipole e0
/// in the initial image: G x*ᵢ ∝ x0ᵢ for the three points, and for every other point j
/// x0ⱼ, G x*ⱼ and e0 are collinear, (x0ⱼ × e0)ᵀ G x*ⱼ = 0. Least squares, ≥ 5 points.
pub fn plane_homography(
    desired: &[Point],
    initial: &[Point],
    e0: &Vec3,
    plane: [usize; 3],
) -> Result<Mat3> {
    if desired.len() < 5 {
        return Err(GeometryError::invalid(
            "points",
            "a virtual plane through three points needs at least 5 matched points",
        ));
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let e = ni.t * e0;
    let e = e / e.norm();
    let mut ata = Mat9::zeros();
    for (j, (x, y)) in pairs.enumerate() {
        if plane.contains(&j) {
            // y × (G x) = 0: three rows, two independent.
            let rows = [
                [
                    0.0,
                    0.0,
                    0.0,
                    -y.z * x.x,
                    -y.z * x.y,
                    -y.z * x.z,
                    y.y * x.x,
                    y.y * x.y,
                    y.y * x.z,
                ],
                [
                    y.z * x.x,
                    y.z * x.y,
                    y.z * x.z,
                    0.0,
                    0.0,
                    0.0,
                    -y.x * x.x,
                    -y.x * x.y,
                    -y.x * x.z,
                ],
                [
                    -y.y * x.x,
                    -y.y * x.y,
                    -y.y * x.z,
                    y.x * x.x,
                    y.x * x.y,
                    y.x * x.z,
                    0.0,
                    0.0,
                    0.0,
                ],
            ];
            for r in rows {
                add_row(&mut ata, &Vec9::from_column_slice(&r));
            }
        } else {
            let c = y.cross(&e);
            let n = c.norm();
            if n == 0.0 {
                continue;
            }
            let c = c / n;
            let mut r = Vec9::zeros();
            for a in 0..3 {
                for b in 0..3 {
                    r[3 * a + b] = c[a] * x[b];
                }
            }
            add_row(&mut ata, &r);
        }
    }
    let (h, conditioning) = null_vector(&ata);
    if conditioning < DEGENERATE {
        return Err(GeometryError::degenerate(
            "plane_points",
            "the three plane points and the epipole do not determine a plane homography \
             (collinear plane points, or the epipole on their line)",
        ));
    }
    finite_or(
        ni.t_inv * mat_of(&h) * nd.t,
        "the virtual-plane homography is not finite",
    )
}

/// A small deterministic generator for sampling (SplitMix64).
#[derive(Debug, Clone)]
pub struct SampleRng(u64);

impl SampleRng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// `k` distinct indices below `n`.
    pub fn sample(&mut self, n: usize, k: usize, out: &mut Vec<usize>) {
        out.clear();
        while out.len() < k {
            let i = (self.next() % n as u64) as usize;
            if !out.contains(&i) {
                out.push(i);
            }
        }
    }
}

/// Limits of the robust search.
pub const RANSAC_MAX_ITERATIONS: usize = 2000;
/// The robust loops look at the clock every this many samples (each costs O(n)).
const DEADLINE_EVERY: usize = 8;
const RANSAC_CONFIDENCE: f64 = 0.999;

/// Least quantile of squares (Rousseeuw's least median, at any `quantile`): over
/// `iterations` random minimal samples, the model whose `quantile` of squared residuals
/// over the matches outside its sample (which it fits exactly) is smallest; returns that
/// quantile and its model. It needs no threshold, so it gives the noise scale MSAC's
/// threshold comes from. No adaptive stop: its own scale would always call the quantile
/// inliers, so the count is the caller's ([`lqs_iterations`]). Deterministic; `None`
/// when no sample gave a model. Stops early at `deadline`, whose caller then gives up.
#[allow(clippy::too_many_arguments)]
pub fn lqs<M>(
    n: usize,
    sample_size: usize,
    iterations: usize,
    quantile: f64,
    fit: impl Fn(&[usize]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    deadline: Deadline,
) -> Option<(f64, M)> {
    if n <= sample_size {
        return None;
    }
    let mut rng = SampleRng::new(0x5EED_1A3D_5000_0001 ^ n as u64);
    let mut best: Option<(f64, M)> = None;
    let (mut sample, mut squares) = (Vec::with_capacity(sample_size), Vec::with_capacity(n));
    for k in 0..iterations.min(RANSAC_MAX_ITERATIONS) {
        if k % DEADLINE_EVERY == 0 && deadline.passed() {
            break;
        }
        rng.sample(n, sample_size, &mut sample);
        let Some(model) = fit(&sample) else { continue };
        // Over the matches outside the sample, which the model fits exactly: with 16
        // matches and 8-point samples the quantile would otherwise be the sample's.
        squares.clear();
        squares.extend((0..n).filter(|j| !sample.contains(j)).map(|j| {
            let r = residual(&model, j);
            if r.is_finite() {
                r * r
            } else {
                f64::INFINITY
            }
        }));
        let at = ((squares.len() as f64 * quantile) as usize).min(squares.len() - 1);
        let median = *squares.select_nth_unstable_by(at, f64::total_cmp).1;
        if best.as_ref().is_none_or(|(b, _)| median < *b) {
            best = Some((median, model));
        }
    }
    best
}

/// Samples for one all-inlier minimal sample at `confidence` when half the matches are
/// outliers: 72 of 4 points, 1,177 of 8 at 99 %.
pub fn lqs_iterations(sample_size: usize, confidence: f64) -> usize {
    let p_good = 0.5f64.powi(sample_size as i32);
    ((1.0 - confidence).ln() / (1.0 - p_good).ln()).ceil() as usize
}

/// MSAC: fit a model to random minimal samples, score Σ min(r², τ²), keep the best.
/// Deterministic for a given input (fixed seed). Returns the inlier mask of the best
/// model (r ≤ τ), or `None` when no sample gave a model. Stops early at `deadline`,
/// whose caller then gives up.
pub fn msac<M>(
    n: usize,
    sample_size: usize,
    max_iterations: usize,
    threshold: f64,
    fit: impl Fn(&[usize]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    deadline: Deadline,
) -> Option<Vec<bool>> {
    if n < sample_size {
        return None;
    }
    let mut rng = SampleRng::new(0x5EED_5E70_0A7B_0001 ^ n as u64);
    let t2 = threshold * threshold;
    let mut best: Option<(f64, Vec<bool>)> = None;
    let mut sample = Vec::with_capacity(sample_size);
    let mut limit = max_iterations.min(RANSAC_MAX_ITERATIONS);
    let mut i = 0;
    while i < limit {
        if i % DEADLINE_EVERY == 0 && deadline.passed() {
            break;
        }
        i += 1;
        rng.sample(n, sample_size, &mut sample);
        let Some(model) = fit(&sample) else { continue };
        let mut score = 0.0;
        let mut mask = vec![false; n];
        for (j, m) in mask.iter_mut().enumerate() {
            let r = residual(&model, j);
            let r2 = if r.is_finite() { r * r } else { f64::INFINITY };
            *m = r2 <= t2;
            score += r2.min(t2);
        }
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            let inliers = mask.iter().filter(|m| **m).count() as f64 / n as f64;
            let p_good = inliers.powi(sample_size as i32);
            if p_good >= 1.0 {
                limit = i;
            } else if p_good > 0.0 {
                let needed = ((1.0 - RANSAC_CONFIDENCE).ln() / (1.0 - p_good).ln()).ceil();
                if needed.is_finite() {
                    limit = limit.min((needed as usize).max(i));
                }
            }
            best = Some((score, mask));
        }
    }
    best.map(|(_, m)| m)
}

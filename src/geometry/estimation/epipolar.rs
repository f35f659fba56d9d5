//! The epipolar geometry of matched points: the fundamental matrix F (normalized 8-point,
//! rank 2, refined on the Sampson error), the calibrated refinement through E, the
//! Sampson distance and correction, and the epipole.

use nalgebra::{SMatrix, SVector};

use super::least_squares::{least_squares, Jacobian, Stopping};
use super::linear::{
    mat_of, normalized_pairs, null_vector, Gram9, Normalization, Point, Vec9, DEGENERATE,
};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{all_finite, Mat3, PointArray, Vec3};
use crate::geometry::path::rotation::{exp_so3, skew};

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

/// The step of the central differences of F in a pose's parameters (radians, and
/// units of the unit translation).
const POSE_STEP: f64 = 1e-7;

/// Levenberg–Marquardt iterations of an estimated fundamental matrix.
pub const F_ITERATIONS: usize = 15;

/// F fitted to the matches, whatever their configuration: the 8-point estimate refined
/// on its Sampson errors (`refine_fundamental`), with the 8-point system's
/// conditioning (small where the points do not determine F).
pub fn fit_fundamental(desired: &[Point], initial: &[Point]) -> Result<(Mat3, f64)> {
    let (f, conditioning) = fundamental_linear(desired, initial)?;
    Ok((
        refine_fundamental(&f, desired, initial, F_ITERATIONS),
        conditioning,
    ))
}

/// The row of x0ᵀ F x* = 0 in F's entries (row-major), x* = `x`, x0 = `y`.
fn epipolar_row(x: &Vec3, y: &Vec3) -> [f64; 9] {
    [
        y.x * x.x,
        y.x * x.y,
        y.x,
        y.y * x.x,
        y.y * x.y,
        y.y,
        x.x,
        x.y,
        1.0,
    ]
}

/// The normalized 8-point fundamental matrix with rank 2 enforced (x0ᵀ F x* = 0, Hartley
/// & Zisserman Alg. 11.1), ≥ 8 points, and the conditioning of its null space (small
/// when the points do not determine F), whatever it is: the coplanarity test fits F to
/// planar points too. One of F's two entry points, with [`fit_fundamental`]; pass it to
/// [`determined`] to refuse an F the points do not determine.
pub fn fundamental_linear(desired: &[Point], initial: &[Point]) -> Result<(Mat3, f64)> {
    if desired.len() < 8 {
        return Err(GeometryError::invalid(
            "points",
            "a non-coplanar target without an epipole needs at least 8 matched points (fundamental matrix)",
        ));
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let mut ata = Gram9::new();
    for (x, y) in pairs {
        ata.add(&epipolar_row(&x, &y));
    }
    let (f, conditioning) = null_vector(&ata.matrix());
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

/// The fundamental matrix of exactly 8 matches (a minimal sample's): the 8 × 9 system of
/// [`fundamental_linear`], its null vector by Gaussian elimination with complete
/// pivoting, where the 9 × 9 eigenproblem costs several times as much, then rank 2.
/// `None` where the last pivot is below [`DEGENERATE`] of the first (the 8 points do not
/// determine F) or F is not finite.
pub fn fundamental_minimal(desired: &[Point], initial: &[Point]) -> Option<Mat3> {
    if desired.len() != 8 || initial.len() != 8 {
        return None;
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let mut a = [[0.0f64; 9]; 8];
    for (row, (x, y)) in a.iter_mut().zip(pairs) {
        *row = epipolar_row(&x, &y);
    }
    // Column k of the eliminated system is F's entry columns[k].
    let mut columns: [usize; 9] = std::array::from_fn(|c| c);
    let mut first = 0.0;
    for k in 0..8 {
        let (mut at, mut pivot) = ((k, k), 0.0);
        for (r, row) in a.iter().enumerate().skip(k) {
            for (c, v) in row.iter().enumerate().skip(k) {
                if v.abs() > pivot {
                    (at, pivot) = ((r, c), v.abs());
                }
            }
        }
        if k == 0 {
            first = pivot;
        }
        // Never NaN: a NaN entry is never chosen, and all-NaN leaves the pivot at 0.
        if pivot <= DEGENERATE * first {
            return None;
        }
        a.swap(k, at.0);
        for row in a.iter_mut() {
            row.swap(k, at.1);
        }
        columns.swap(k, at.1);
        let (done, rest) = a.split_at_mut(k + 1);
        let top = &done[k];
        for row in rest {
            let m = row[k] / top[k];
            for c in k..9 {
                row[c] -= m * top[c];
            }
        }
    }
    // The free unknown at 1, the others by back-substitution.
    let mut x = [0.0; 9];
    x[8] = 1.0;
    for k in (0..8).rev() {
        let s: f64 = (k + 1..9).map(|j| a[k][j] * x[j]).sum();
        x[k] = -s / a[k][k];
    }
    let mut f = Vec9::zeros();
    for (k, &c) in columns.iter().enumerate() {
        f[c] = x[k];
    }
    let f = ni.t.transpose() * rank2(&mat_of(&f))? * nd.t;
    let norm = f.norm();
    (norm > 0.0 && all_finite(&f)).then(|| f / norm)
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

/// The stopping rule of the refinements on the Sampson errors: a step that gains less
/// than 1e-6 of the cost is the last. What is left then is of that order, about 1e-3 σ
/// in pixels (on a detector's hundreds of matches the last 4–7 of 15 steps went to such
/// gains); an exact fit still converges to its floor, gaining most of its cost a step.
fn sampson_stopping(iterations: usize) -> Stopping {
    Stopping {
        iterations,
        tries: 8,
        min_gain: 1e-6,
    }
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
fn refine_fundamental(f: &Mat3, desired: &[Point], initial: &[Point], iterations: usize) -> Mat3 {
    // Steps are taken on F in Hartley-normalized coordinates, where its entries are of one
    // size; the residuals are the Sampson distances in pixels of the pixel F.
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let to_pixels = |g: &Mat3| ni.t.transpose() * g * nd.t;
    let sampson = sampson_residuals(desired, initial);
    let start = ni.t_inv.transpose() * f * nd.t_inv;
    // The Sampson error's gradient in F, written out: central differences cost 18
    // passes over the matches a step, which a detector's hundreds make the bulk.
    let normal = |g: &Mat3, _: &PointArray<f64>| {
        let f = to_pixels(g);
        // Steps stay on the rank-2 matrices: off the normal u₃v₃ᵀ of that manifold at g.
        let svd = g.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let normal_dir = u.column(2) * v_t.row(2);
        let normal_dir = Vec9::from_column_slice(normal_dir.transpose().as_slice());
        let (mut jtj, mut jtr) = (Gram9::new(), Vec9::zeros());
        for (d, i) in desired.iter().zip(initial) {
            let Some(([a, b, c, e], r)) = sampson_gradient(&f, d, i) else {
                continue;
            };
            // Carried to g by F = Tᵢᵀ g T*: each outer product p qᵀ becomes (Tᵢ p)(T* q)ᵀ.
            let (ta, tb, tc, te) = (ni.t * a, nd.t * b, ni.t * c, nd.t * e);
            let mut row: [f64; 9] =
                std::array::from_fn(|j| ta[j / 3] * tb[j % 3] - tc[j / 3] * te[j % 3]);
            let along = (0..9).map(|j| row[j] * normal_dir[j]).sum::<f64>();
            for (v, n) in row.iter_mut().zip(normal_dir.iter()) {
                *v -= n * along;
            }
            jtj.add(&row);
            for (t, v) in jtr.iter_mut().zip(&row) {
                *t += v * r;
            }
        }
        Some((jtj.matrix(), jtr))
    };
    let (g, _) = least_squares(
        start / start.norm(),
        sampson_stopping(iterations),
        Jacobian::Analytic(normal),
        |g, p| rank2(&(g + mat_of(p))),
        |g, out| sampson(&to_pixels(g), out),
    );
    let f = to_pixels(&g);
    f / f.norm()
}

/// F refined as a calibrated camera's: F = K⁻ᵀ \[t\]× R K⁻¹ with R a rotation and t a unit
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
    let [start, ..] = essential_poses(&(k.transpose() * f * k))?;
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
    // J = ∂r/∂F · ∂F/∂p: the pose's 5 directions by central differences of F alone (a
    // 3 × 3 each), the residuals' gradients in F written out, one pass over the matches.
    let normal = |pose: &(Mat3, Vec3), _: &PointArray<f64>| {
        let mut df = [Mat3::zeros(); 5];
        for (k, d) in df.iter_mut().enumerate() {
            let step = SVector::<f64, 5>::from_fn(|j, _| if j == k { POSE_STEP } else { 0.0 });
            let plus = fundamental(&moved(pose, &step)?);
            let minus = fundamental(&moved(pose, &-step)?);
            *d = (plus - minus) / (2.0 * POSE_STEP);
        }
        let f = fundamental(pose);
        let (mut jtj, mut jtr) = (SMatrix::<f64, 5, 5>::zeros(), SVector::<f64, 5>::zeros());
        for (d, i) in desired.iter().zip(initial) {
            let Some(([a, b, c, e], r)) = sampson_gradient(&f, d, i) else {
                continue;
            };
            let row = SVector::<f64, 5>::from_fn(|k, _| a.dot(&(df[k] * b)) - c.dot(&(df[k] * e)));
            jtj += row * row.transpose();
            jtr += row * r;
        }
        Some((jtj, jtr))
    };
    let stop = sampson_stopping(iterations);
    let (pose, cost) = least_squares(
        start,
        stop,
        Jacobian::Analytic(normal),
        moved,
        |pose, out| sampson(&fundamental(pose), out),
    );
    let f = fundamental(&pose);
    (cost.is_finite() && all_finite(&f)).then(|| f / f.norm())
}

/// The four (R, t) of an essential matrix, E = [t]× R (Hartley & Zisserman §9.6.2):
/// (U W Vᵀ, ±u₃) and (U Wᵀ Vᵀ, ±u₃), with the singular values in decreasing order and
/// U, V made rotations. `None` when E has no SVD.
pub(super) fn essential_poses(e: &Mat3) -> Option<[(Mat3, Vec3); 4]> {
    let svd = e.svd(true, true);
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
    let t: Vec3 = u.column(2).into_owned();
    let (r1, r2) = (u * w * v_t, u * w.transpose() * v_t);
    Some([(r1, t), (r1, -t), (r2, t), (r2, -t)])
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
pub(super) fn sampson_residual(f: &Mat3, desired: &Point, initial: &Point) -> f64 {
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

/// The Sampson residual r = yᵀFx / ‖(Fx)₁₂, (Fᵀy)₁₂‖ of a match and its gradient in F,
/// ∂r/∂F = a bᵀ − c eᵀ, as ([a, b, c, e], r); `None` where r is not defined. Written
/// out for the refinements' Jacobians (a pass over the matches instead of one per
/// parameter and direction).
pub(super) fn sampson_gradient(
    f: &Mat3,
    desired: &Point,
    initial: &Point,
) -> Option<([Vec3; 4], f64)> {
    let (x, y) = (
        Vec3::new(desired.x, desired.y, 1.0),
        Vec3::new(initial.x, initial.y, 1.0),
    );
    let (fx, fty) = (f * x, f.transpose() * y);
    let s2 = fx.x * fx.x + fx.y * fx.y + fty.x * fty.x + fty.y * fty.y;
    if s2.is_nan() || s2 <= 0.0 {
        return None;
    }
    let (e, s) = (y.dot(&fx), s2.sqrt());
    let k = e / s2;
    let a = (y - Vec3::new(fx.x, fx.y, 0.0) * k) / s;
    let c = y / s;
    Some(([a, x, c, Vec3::new(fty.x, fty.y, 0.0) * k], e / s))
}

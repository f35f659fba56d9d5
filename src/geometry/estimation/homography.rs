//! The homography of matched points: normalized DLT (Hartley & Zisserman, Alg. 4.2),
//! refined on the transfer error, then on the Sampson error of both images.

use super::least_squares::{least_squares, Jacobian, Stopping};
use super::linear::{
    finite_or, mat_of, normalized_pairs, null_vector, KroneckerGram, Normalization, Point, Vec9,
    DEGENERATE,
};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{all_finite, Mat3, PointArray, Vec3};
use nalgebra::{SMatrix, SVector};

/// Normalized DLT of the homography (Hartley & Zisserman, Alg. 4.2), ≥ 4 points.
pub fn homography_dlt(desired: &[Point], initial: &[Point]) -> Result<Mat3> {
    if desired.len() < 4 {
        return Err(GeometryError::invalid(
            "points",
            "at least 4 matched points are needed for a homography",
        ));
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let mut ata = KroneckerGram::new();
    for (x, y) in pairs {
        ata.add_point(&x, &y);
    }
    let (h, conditioning) = null_vector(&ata.matrix());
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

/// The homography of exactly 4 matches (a minimal sample's): x0 × H x* = 0 as 8 equations
/// in Hartley-normalized coordinates with h₃₃ = 1 (the desired points' centroid, there
/// the origin, maps to a finite point), solved by LU; the DLT's 9 × 9 eigenproblem gives
/// the same H at several times the cost. `None` where three points of either image are
/// collinear, or the system is singular.
pub fn homography_minimal(desired: &[Point], initial: &[Point]) -> Option<Mat3> {
    if desired.len() != 4 || initial.len() != 4 {
        return None;
    }
    let (nd, ni, pairs) = normalized_pairs(desired, initial);
    let (xs, ys): (Vec<Vec3>, Vec<Vec3>) = pairs.unzip();
    let triples = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];
    for p in [&xs, &ys] {
        if triples
            .iter()
            .any(|&[i, j, k]| p[i].cross(&p[j]).dot(&p[k]).abs() < DEGENERATE)
        {
            return None;
        }
    }
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (j, (x, y)) in xs.iter().zip(&ys).enumerate() {
        let (u, v) = (y.x, y.y);
        let (r, q) = (2 * j, 2 * j + 1);
        // u (h₃₁x + h₃₂y + 1) = h₁₁x + h₁₂y + h₁₃, and so for v with the second row.
        a.row_mut(r)
            .copy_from_slice(&[x.x, x.y, 1.0, 0.0, 0.0, 0.0, -u * x.x, -u * x.y]);
        a.row_mut(q)
            .copy_from_slice(&[0.0, 0.0, 0.0, x.x, x.y, 1.0, -v * x.x, -v * x.y]);
        (b[r], b[q]) = (u, v);
    }
    let h = a.lu().solve(&b)?;
    let h = Mat3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0);
    let g = ni.t_inv * h * nd.t;
    all_finite(&g).then_some(g)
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
    let h = ni.t * g * nd.t_inv;
    let h = h / h.norm();
    // Residuals (x, y) of each point in normalized units; J written out.
    let residuals = |h: &Mat3, out: &mut PointArray<f64>| {
        out.clear();
        for (x, y) in xs.iter().zip(&ys) {
            let w = h * x;
            out.extend([w.x / w.z - y.x, w.y / w.z - y.y]);
        }
    };
    let normal = |h: &Mat3, r: &PointArray<f64>| {
        let mut jtj = KroneckerGram::new();
        let mut jtr = Vec9::zeros();
        for (k, x) in xs.iter().enumerate() {
            let w = h * x;
            let iz = 1.0 / w.z;
            let (px, py) = (w.x * iz, w.y * iz);
            let a = x * iz;
            // ∂/∂h of π(h x)'s two coordinates: (1, 0, −px) ⊗ a and (0, 1, −py) ⊗ a.
            jtj.add(&[1.0, 0.0, -px, 1.0, -py, px * px + py * py], &a);
            let (rx, ry) = (r[2 * k], r[2 * k + 1]);
            let rw = -(px * rx + py * ry);
            for c in 0..3 {
                jtr[c] += a[c] * rx;
                jtr[3 + c] += a[c] * ry;
                jtr[6 + c] += a[c] * rw;
            }
        }
        Some((jtj.matrix(), jtr))
    };
    let moved = |h: &Mat3, p: &Vec9| {
        let c = h + mat_of(p);
        Some(c / c.norm())
    };
    let stop = Stopping {
        iterations,
        tries: 10,
        min_gain: 1e-10,
    };
    let (h, _) = least_squares(h, stop, Jacobian::Analytic(normal), moved, residuals);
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
        let mut ata = KroneckerGram::new();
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
            // The rows (0, −1, v) ⊗ x and (1, 0, −u) ⊗ x of ε weighed by
            // (JJᵀ)⁻¹ = [c −b; −b a]/det: W = P (JJᵀ)⁻¹ Pᵀ, P those two weight vectors.
            let (c, b, a) = (c / det, -b / det, a / det);
            ata.add(
                &[
                    a,
                    -b,
                    -a * u + b * v,
                    c,
                    -c * v + b * u,
                    c * v * v + a * u * u - 2.0 * b * u * v,
                ],
                &x,
            );
        }
        let (next, _) = null_vector(&ata.matrix());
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

/// The Sampson error of a homography, ε = (x0 × G x*)₁,₂ over its first-order spread in
/// both images: ε ᵀ(J Jᵀ)⁻¹ ε ≈ the squared geometric distance of the match to the model
/// in the 4-D space of (x*, x0) (Hartley & Zisserman, eq. 4.13). Squared pixels.
pub fn homography_sampson_squared(g: &Mat3, desired: &Point, initial: &Point) -> f64 {
    let (e, [a, b, c]) = sampson_terms(g, desired, initial);
    let det = a * c - b * b;
    if det.is_nan() || det <= 0.0 {
        return f64::INFINITY;
    }
    (c * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det
}

/// ε = (x0 × G x*)₁,₂ and the entries (a, b, c) of its spread J Jᵀ = [a b; b c], J its
/// derivative in (x*, y*, u, v): the terms of the Sampson error.
pub(super) fn sampson_terms(g: &Mat3, desired: &Point, initial: &Point) -> ([f64; 2], [f64; 3]) {
    let h = g * Vec3::new(desired.x, desired.y, 1.0);
    let (u, v) = (initial.x, initial.y);
    let e = [v * h.z - h.y, h.x - u * h.z];
    // ∂ε/∂(x*, y*, u, v).
    let j = [
        [v * g.m31 - g.m21, v * g.m32 - g.m22, 0.0, h.z],
        [g.m11 - u * g.m31, g.m12 - u * g.m32, -h.z, 0.0],
    ];
    let dot = |a: &[f64; 4], b: &[f64; 4]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    (e, [dot(&j[0], &j[0]), dot(&j[0], &j[1]), dot(&j[1], &j[1])])
}

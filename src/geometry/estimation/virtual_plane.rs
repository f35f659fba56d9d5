//! The homography of a virtual plane through three matches: from F, or from the epipole.

use super::epipolar::{epipole_of, onto_epipolar};
use super::linear::{
    finite_or, mat_of, normalized_pairs, null_vector, Gram9, Normalization, Point, DEGENERATE,
};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::rotation::skew;

/// The homography of the plane through the three matches `plane` that the epipolar
/// geometry F holds exactly: G = \[e0\]× F + e0 vᵀ, for which F ∝ \[e0\]× G (Hartley &
/// Zisserman, result 13.6; docs/MATH.md, "Estimating from matched points"). The three
/// matches are first moved onto F (their ML positions given F), which makes each give
/// one exact equation vᵀx* = −(x0 × A x*)·(x0 × e0)/‖x0 × e0‖², A = \[e0\]× F: so the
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
    // F in normalized coordinates, where \[e0\]× F is of one scale.
    let fh = ni.t_inv.transpose() * f * nd.t_inv;
    let e = epipole_of(&fh).ok_or_else(degenerate)?;
    let a = skew(&e) * fh;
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
    let mut ata = Gram9::new();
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
                ata.add(&r);
            }
        } else {
            let c = y.cross(&e);
            let n = c.norm();
            if n == 0.0 {
                continue;
            }
            let c = c / n;
            let mut r = [0.0; 9];
            for a in 0..3 {
                for b in 0..3 {
                    r[3 * a + b] = c[a] * x[b];
                }
            }
            ata.add(&r);
        }
    }
    let (h, conditioning) = null_vector(&ata.matrix());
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

//! SO(3) helpers (Section 3.1 of the paper) and the rotation part of a collineation.
//!
//! nalgebra 0.35 returns a wrong axis at exactly φ = π from `Rotation3::scaled_axis()`
//! (docs/MATH.md, "Numerical hazards"), so the logarithm here goes through a unit quaternion
//! computed by Shepperd's method, which is exact at and near π.

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{Mat3, Vec3};

/// Angles within this distance of π are reported as a half-turn: two geodesics exist.
pub const HALF_TURN_EPS: f64 = 1e-7;

/// Whether G0 fails to say which way R0 turns: within [`HALF_TURN_EPS`] of π, or where the
/// part of G0 the planned motion leaves out (`misfit`, relative, in the frame R0 is
/// read in) could reverse the antisymmetric part of R0, whose size near π is
/// cos(φ/2) = π/2 − φ/2 to first order (docs/MATH.md, "Near a half-turn").
pub fn direction_undetermined(angle: f64, misfit: f64) -> bool {
    std::f64::consts::PI - angle < HALF_TURN_EPS || (0.5 * angle).cos() <= 2.0 * misfit
}

/// The skew-symmetric matrix \[r\] of the paper (Section 3.1), \[r\] x = r × x.
pub fn skew(r: &Vec3) -> Mat3 {
    Mat3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

/// sin(x)/x and (1 − cos x)/x², by series near zero.
fn rodrigues_coefficients(x: f64) -> (f64, f64) {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        (
            1.0 - x2 / 6.0 + x2 * x2 / 120.0,
            0.5 - x2 / 24.0 + x2 * x2 / 720.0,
        )
    } else {
        let h = (0.5 * x).sin();
        (x.sin() / x, 2.0 * h * h / (x * x))
    }
}

/// e^\[r\] by the Rodrigues formula, eq. (7).
pub fn exp_so3(r: &Vec3) -> Mat3 {
    let (a, b) = rodrigues_coefficients(r.norm());
    let s = skew(r);
    Mat3::identity() + s * a + s * s * b
}

/// The rotation closest to `m` in the Frobenius norm (polar factor with det +1), or
/// `None` when `m` is not finite or too far from full rank to have one.
pub fn nearest_rotation(m: &Mat3) -> Option<Mat3> {
    if !crate::geometry::linalg::all_finite(m) {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Mat3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    crate::geometry::linalg::all_finite(&r).then_some(r)
}

/// Unit quaternion (w, x, y, z) with w ≥ 0 of a rotation matrix (Shepperd's method).
fn quaternion_of(r: &Mat3) -> [f64; 4] {
    let tr = r.trace();
    let (r00, r11, r22) = (r[(0, 0)], r[(1, 1)], r[(2, 2)]);
    let mut q = if tr >= r00 && tr >= r11 && tr >= r22 {
        let w = 0.5 * (1.0 + tr).max(0.0).sqrt();
        let f = 0.25 / w;
        [
            w,
            (r[(2, 1)] - r[(1, 2)]) * f,
            (r[(0, 2)] - r[(2, 0)]) * f,
            (r[(1, 0)] - r[(0, 1)]) * f,
        ]
    } else if r00 >= r11 && r00 >= r22 {
        let x = 0.5 * (1.0 + r00 - r11 - r22).max(0.0).sqrt();
        let f = 0.25 / x;
        [
            (r[(2, 1)] - r[(1, 2)]) * f,
            x,
            (r[(0, 1)] + r[(1, 0)]) * f,
            (r[(0, 2)] + r[(2, 0)]) * f,
        ]
    } else if r11 >= r22 {
        let y = 0.5 * (1.0 - r00 + r11 - r22).max(0.0).sqrt();
        let f = 0.25 / y;
        [
            (r[(0, 2)] - r[(2, 0)]) * f,
            (r[(0, 1)] + r[(1, 0)]) * f,
            y,
            (r[(1, 2)] + r[(2, 1)]) * f,
        ]
    } else {
        let z = 0.5 * (1.0 - r00 - r11 + r22).max(0.0).sqrt();
        let f = 0.25 / z;
        [
            (r[(1, 0)] - r[(0, 1)]) * f,
            (r[(0, 2)] + r[(2, 0)]) * f,
            (r[(1, 2)] + r[(2, 1)]) * f,
            z,
        ]
    };
    if q[0] < 0.0 {
        q.iter_mut().for_each(|c| *c = -*c);
    }
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    q.map(|c| c / n)
}

/// The rotation vector r = φu of a rotation matrix, φ in [0, π] (eqs. (8)–(9), with the
/// case Trace(R) = −1 handled). The flag is true when φ is within [`HALF_TURN_EPS`] of π,
/// where −r is an equally short logarithm.
pub fn log_so3(r: &Mat3) -> (Vec3, bool) {
    let [w, x, y, z] = quaternion_of(r);
    let v = Vec3::new(x, y, z);
    let s = v.norm();
    let angle = 2.0 * s.atan2(w);
    let rv = if s < 1e-300 {
        Vec3::zeros()
    } else if angle < 1e-6 {
        v * (2.0 / w)
    } else {
        v * (angle / s)
    };
    (rv, std::f64::consts::PI - angle < HALF_TURN_EPS)
}

/// The rotation part M = K R0 K⁻¹ of a collineation, stored in a form that gives its
/// principal powers directly:
///
/// M^s = I + sin(sφ) U + (1 − cos(sφ)) U²,   U = K\[u\]K⁻¹, R0 = e^(φ\[u\])
///
/// which is eq. (12) of the paper with {g} = φU (docs/MATH.md, "One formula for all cases").
#[derive(Debug, Clone, PartialEq)]
pub struct SimilarRotation {
    /// φ in [0, π].
    pub angle: f64,
    /// U = K\[u\]K⁻¹ (zero when φ = 0).
    pub u: Mat3,
    /// U² = K\[u\]²K⁻¹, computed in the better-conditioned of two ways.
    pub u2: Mat3,
    /// True when φ is within [`HALF_TURN_EPS`] of π: two geodesics are equally short.
    pub half_turn: bool,
}

impl SimilarRotation {
    /// The identity (no rotation).
    pub fn identity() -> Self {
        Self {
            angle: 0.0,
            u: Mat3::zeros(),
            u2: Mat3::zeros(),
            half_turn: false,
        }
    }

    /// From a rotation vector of R0 and the intrinsics matrix (K, K⁻¹).
    pub fn from_rotation_vector(r0: &Vec3, k: &Mat3, k_inv: &Mat3) -> Self {
        let angle = r0.norm();
        if angle == 0.0 {
            return Self::identity();
        }
        let s = skew(&(r0 / angle));
        Self {
            angle,
            u: k * s * k_inv,
            u2: k * (s * s) * k_inv,
            half_turn: std::f64::consts::PI - angle < HALF_TURN_EPS,
        }
    }

    /// From a matrix M with det M = 1 that is similar to a rotation, without K
    /// (Proposition 1, with the corrected eq. (13)):
    /// 2 sin φ = √(−tr(A²)/2) with A = M − M⁻¹ = 2 sin φ U, and
    /// cos φ = (tr M + tr M⁻¹ − 2)/4. Near π, U² comes from
    /// K uuᵀK⁻¹ = (M + M⁻¹ − 2cos φ I)/(2(1 − cos φ)), which stays well conditioned.
    ///
    /// At an exact half-turn M − M⁻¹ vanishes and the path depends on K (M = 2P − I
    /// is the same for many K): that case is refused.
    pub fn from_collineation(m: &Mat3) -> Result<Self> {
        let m_inv = m
            .try_inverse()
            .ok_or_else(|| GeometryError::degenerate("g0", "the collineation is singular"))?;
        let a = m - m_inv;
        let two_sin = (-(a * a).trace() * 0.5).max(0.0).sqrt();
        let cos = ((m.trace() + m_inv.trace() - 2.0) * 0.25).clamp(-1.0, 1.0);
        let scale = m.norm().max(m_inv.norm());
        if two_sin <= 1e-13 * scale {
            if cos > 0.0 {
                return Ok(Self::identity());
            }
            return Err(GeometryError::degenerate(
                "g0",
                "a rotation of exactly π: two geodesics are equally short and, without \
                 intrinsics, the path between them is not determined by G0; give `k`",
            ));
        }
        let angle = (0.5 * two_sin).atan2(cos);
        let u = a / two_sin;
        let u2 = if cos >= 0.0 {
            u * u
        } else {
            (m + m_inv - Mat3::identity() * (2.0 * cos)) / (2.0 * (1.0 - cos)) - Mat3::identity()
        };
        Ok(Self {
            angle,
            u,
            u2,
            half_turn: std::f64::consts::PI - angle < HALF_TURN_EPS,
        })
    }

    /// M^s, the principal power (Rodrigues form, eq. (12)).
    #[inline]
    pub fn power(&self, s: f64) -> Mat3 {
        let x = s * self.angle;
        let h = (0.5 * x).sin();
        Mat3::identity() + self.u * x.sin() + self.u2 * (2.0 * h * h)
    }

    /// log M = φU = K log(R0) K⁻¹.
    #[inline]
    pub fn log(&self) -> Mat3 {
        self.u * self.angle
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn log_is_right_at_and_near_pi() {
        for axis in [
            Vec3::new(1.0, 2.0, -0.5),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
        ] {
            let u = axis.normalize();
            for angle in [PI, PI - 1e-9, PI - 1e-5, 3.0, 1e-9, 0.5] {
                let r = exp_so3(&(u * angle));
                let (rv, half) = log_so3(&r);
                let back = exp_so3(&rv);
                assert!(
                    (back - r).norm() < 1e-12,
                    "angle {angle}: {}",
                    (back - r).norm()
                );
                assert!((rv.norm() - angle).abs() < 1e-9, "angle {angle}");
                assert_eq!(half, PI - angle < HALF_TURN_EPS);
            }
        }
    }

    #[test]
    fn similar_rotation_from_matrix_matches_k_route() {
        let k = Mat3::new(800.0, 0.5, 320.0, 0.0, 780.0, 240.0, 0.0, 0.0, 1.0);
        let k_inv = k.try_inverse().unwrap();
        for angle in [1e-6, 0.3, 2.0, PI - 1e-4, PI - 1e-8] {
            let r0 = Vec3::new(0.3, -0.8, 0.5).normalize() * angle;
            let m = k * exp_so3(&r0) * k_inv;
            let a = SimilarRotation::from_collineation(&m).unwrap();
            let b = SimilarRotation::from_rotation_vector(&r0, &k, &k_inv);
            for s in [0.0, 0.25, 0.5, 1.0] {
                let (pa, pb) = (a.power(s), b.power(s));
                let tol = if angle > 3.0 { 1e-6 } else { 1e-9 };
                assert!((pa - pb).norm() / pb.norm() < tol, "angle {angle} s {s}");
            }
        }
        let half = k * exp_so3(&(Vec3::new(0.0, 1.0, 0.0) * PI)) * k_inv;
        assert!(SimilarRotation::from_collineation(&half).is_err());
    }
}

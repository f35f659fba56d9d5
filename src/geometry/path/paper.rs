//! The paper's closed forms, as printed and as corrected (`docs/MATH.md`, "Where the
//! printed paper is wrong"). The service plans with [`crate::geometry::path::collineation::CollineationPath`]; these
//! exist so that the tests can hold the unified formula against Propositions 1 and 2 and
//! pin the printed errors of eqs. (13), (19), (21), (26) and Section 5 against a
//! physical ground truth.

use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::rotation::exp_so3;
use crate::geometry::times::timing_q;

/// Which version of an equation to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Printing {
    /// As printed in the paper.
    AsPrinted,
    /// As corrected in docs/MATH.md.
    Corrected,
}

/// φ of a pure-rotation collineation, eq. (13):
/// printed arccos(½ D0^(−1/3) T0 − 1); corrected arccos((D0^(−1/3) T0 − 1)/2).
pub fn eq13_angle(g0: &Mat3, printing: Printing) -> f64 {
    let x = g0.determinant().cbrt().recip() * g0.trace();
    let c = match printing {
        Printing::AsPrinted => 0.5 * x - 1.0,
        Printing::Corrected => (x - 1.0) / 2.0,
    };
    c.clamp(-1.0, 1.0).acos()
}

/// Proposition 1, eqs. (11), (12), (14), with φ from eq. (13) in the chosen printing:
/// G(t) = G0 Γ(g0, q(t)) / λ, λ = D0^(1/3), in the scale where G(1) = I.
pub fn proposition1(g0: &Mat3, t: f64, printing: Printing) -> Option<Mat3> {
    let d = g0.determinant().cbrt();
    let phi = eq13_angle(g0, printing);
    let g0_inv = g0.try_inverse()?;
    let q = timing_q(t);
    let g = if phi.sin().abs() < 1e-300 {
        Mat3::zeros()
    } else {
        (g0_inv * d - g0 / d) * (phi / (2.0 * phi.sin()))
    };
    let (a, b) = if phi == 0.0 {
        (q, q * q / 2.0)
    } else {
        ((phi * q).sin() / phi, (1.0 - (phi * q).cos()) / (phi * phi))
    };
    let gamma = Mat3::identity() + g * a + g * g * b;
    Some(g0 * gamma / d)
}

/// Proposition 2, eq. (18): G(t) = q I + (1 − q) G0/α0 for a chosen root α0 of eq. (19).
pub fn proposition2(g0: &Mat3, alpha0: f64, t: f64) -> Mat3 {
    let q = timing_q(t);
    Mat3::identity() * q + g0 * ((1.0 - q) / alpha0)
}

/// The three real roots of eq. (19), 2α³ − T0α² + D0 = 0.
pub fn eq19_roots(g0: &Mat3) -> Vec<f64> {
    crate::geometry::path::collineation::eq19_roots(g0).into_vec()
}

/// Proposition 3, eq. (21) with Γ = K e^(\[r0\] q) K⁻¹, \[r0\] = log R0ᵀ (eq. (22)):
/// printed (1 − q)Φ0 + (G0 + Φ0)Γ; corrected (1 − q)Φ0 + (G(0) − Φ0)Γ.
/// `g_initial` is G(0) in the scale where G(1) = I, `r0` the rotation vector of R0.
pub fn proposition3(
    g_initial: &Mat3,
    phi0: &Mat3,
    k: &Mat3,
    r0: &Vec3,
    t: f64,
    printing: Printing,
) -> Option<Mat3> {
    let q = timing_q(t);
    let k_inv = k.try_inverse()?;
    let gamma = k * exp_so3(&(-r0 * q)) * k_inv;
    Some(match printing {
        Printing::AsPrinted => phi0 * (1.0 - q) + (g_initial + phi0) * gamma,
        Printing::Corrected => phi0 * (1.0 - q) + (g_initial - phi0) * gamma,
    })
}

/// βᵢ by eq. (26): sign(−[G0 x*ᵢ ∧ x0ᵢ]₁ / [e0 ∧ x0ᵢ]₁) ‖G0 x*ᵢ ∧ x0ᵢ‖ / ‖e0 ∧ x0ᵢ‖. Its
/// sign rests on the first components alone, which vanish together for a point on the
/// epipole's image row; there image noise decides it (docs/MATH.md, eq. (26)). The service
/// takes βᵢ by least squares over all three components instead.
pub fn eq26_beta(g_initial: &Mat3, e0: &Vec3, desired: &Vec3, initial: &Vec3) -> f64 {
    let a = (g_initial * desired).cross(initial);
    let b = e0.cross(initial);
    (-a.x / b.x).signum() * a.norm() / b.norm()
}

/// The pixel collineation of a Euclidean homography `h`, Section 5's first line:
/// printed K⁺ H K; corrected K H K⁺ (with eq. (1), x ∝ K H K⁻¹ x*).
pub fn section5_collineation(k: &Mat3, h: &Mat3, printing: Printing) -> Option<Mat3> {
    let k_inv = k.try_inverse()?;
    Some(match printing {
        Printing::AsPrinted => k_inv * h * k,
        Printing::Corrected => k * h * k_inv,
    })
}

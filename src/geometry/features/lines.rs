//! Lines in the plan (docs/MATH.md, "Lines"): the two given points of each desired line
//! travel as points do, hᵢ(t) = G(t) x*ᵢ + βᵢ e(t), with βᵢ such that the initial
//! transfer lies on the initial line; the line at t is their join, given as (ρ, θ).

use crate::geometry::estimation::dehomogenize;
use crate::geometry::estimation::lines::LineMatch;
use crate::geometry::linalg::{Mat3, Vec3};

/// A line of the plan: its ends' β and how its (ρ, θ) is oriented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedLine {
    /// β of the two desired points (0 for a line on the reference plane).
    pub beta: [f64; 2],
    /// The largest distance (px) of the line's points to the transferred line at t = 0
    /// (`estimation::lines::line_error`); 0 for a line off the plane, which fixes its β instead.
    pub residual_px: f64,
    pub inlier: bool,
    /// x*₁ × x*₂: the desired line through its two points, which a line on the
    /// reference plane carries by the cofactors of G(t).
    pub desired_line: Vec3,
    /// ±1: the sign that makes ρ(0) ≥ 0.
    sign: f64,
    /// θ(0), in (−π, π], and (cos θ0, sin θ0).
    theta0: f64,
    direction0: (f64, f64),
}

/// β of a point x* of a desired line whose initial line is l0: G0 x* + β e0 on l0, so
/// β = −l0ᵀG0x* / l0ᵀe0 (docs/MATH.md, "Lines"). 0 without an epipole, and where l0
/// passes through e0: the line then lies in an epipolar plane, and every β gives the
/// same image line along the path.
pub(super) fn beta_on_initial_line(g0: &Mat3, epipole: Option<&Vec3>, l0: &Vec3, x: &Vec3) -> f64 {
    let Some(e) = epipole else { return 0.0 };
    let (on, toward) = (l0.dot(&(g0 * x)), l0.dot(e));
    let scale = l0.norm() * e.norm();
    if toward.abs() <= 1e-12 * scale || !(on / toward).is_finite() {
        0.0
    } else {
        -on / toward
    }
}

impl PlannedLine {
    /// The plan of a line under G0 and e0 (none for a plane or a rotation), with its
    /// `estimation::lines::line_error` under G0 (used without an epipole); `None` when its two points map
    /// to infinity or to one point at t = 0.
    pub(super) fn new(
        g0: &Mat3,
        epipole: Option<&Vec3>,
        line: &LineMatch,
        line_error: f64,
        inlier: bool,
    ) -> Option<Self> {
        let l0 = line.initial_line();
        let xs = line.desired().map(|p| Vec3::new(p.x, p.y, 1.0));
        let beta = xs.map(|x| beta_on_initial_line(g0, epipole, &l0, &x));
        let residual_px = if epipole.is_some() { 0.0 } else { line_error };
        // Where the two points start: G0 x* + β e0.
        let start = |x: &Vec3, b: f64| {
            let h = g0 * x + epipole.map_or(Vec3::zeros(), |e| e * b);
            dehomogenize(&h).map(|p| [p.x, p.y])
        };
        let [p, q] = [start(&xs[0], beta[0])?, start(&xs[1], beta[1])?];
        let l = join(p, q);
        let sign = if l[2] > 0.0 { -1.0 } else { 1.0 };
        let theta0 = (sign * l[1]).atan2(sign * l[0]);
        Some(Self {
            beta,
            residual_px: if residual_px.is_finite() {
                residual_px
            } else {
                f64::MAX
            },
            inlier,
            desired_line: xs[0].cross(&xs[1]),
            sign,
            theta0,
            direction0: (theta0.cos(), theta0.sin()),
        })
    }

    /// Whether the line lies on the reference plane (β = 0 at both points): it then
    /// moves as l(t) = cof(G(t)) l* (`cofactors`, docs/MATH.md "Lines").
    pub fn on_plane(&self) -> bool {
        self.beta == [0.0, 0.0]
    }

    /// (ρ, θ) of the image line l (homogeneous), with x cos θ + y sin θ = ρ, and (ρ̇, θ̇)
    /// from its rate l̇ (docs/MATH.md, "Lines"), θ given as its turn from θ(0), (across,
    /// along), whose arctangent [`PlannedLine::theta`] takes apart: a sample's
    /// arctangents run in a loop of their own. `behind` when l is the join of the two
    /// points' images times a negative product of their depths. ρ(0) ≥ 0. `None` where
    /// the points meet.
    ///
    /// l is h₁ × h₂ of the two points hᵢ = G xᵢ + βᵢ e, l̇ = ḣ₁ × h₂ + h₁ × ḣ₂; for a line
    /// on the reference plane, (G x₁) × (G x₂) = cof(G) (x₁ × x₂) (`cofactors`, docs/MATH.md "Lines").
    #[inline(always)]
    pub fn polar_turn(
        &self,
        l: &Vec3,
        l_dot: &Vec3,
        behind: bool,
    ) -> Option<(f64, [f64; 2], [f64; 2])> {
        let (a, b, c) = (l.x, l.y, l.z);
        let (da, db, dc) = (l_dot.x, l_dot.y, l_dot.z);
        let nn = a * a + b * b;
        let n = nn.sqrt();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        let s = if behind { -self.sign } else { self.sign };
        let inv_n = 1.0 / n;
        let inv_nn = inv_n * inv_n;
        // The turn of s (a, b) from (cos θ0, sin θ0).
        let (c0, s0) = self.direction0;
        let turn = [s * (c0 * b - s0 * a), s * (c0 * a + s0 * b)];
        let rho = -s * c * inv_n;
        let dn = (a * da + b * db) * inv_n;
        let d_theta = (a * db - b * da) * inv_nn;
        let d_rho = -s * (dc * n - c * dn) * inv_nn;
        Some((rho, turn, [d_rho, d_theta]))
    }

    /// θ from the turn (across, along) of [`PlannedLine::polar_turn`], in θ(0) + (−π, π]:
    /// continuous while the line turns by less than half a turn from where it began.
    #[inline(always)]
    pub fn theta(&self, [across, along]: [f64; 2]) -> f64 {
        // Within a quarter turn (nearly always) the arctangent needs no quadrant.
        let turned = if along > 0.0 {
            atan_right(across, along)
        } else {
            across.atan2(along)
        };
        self.theta0 + turned
    }

    /// [`PlannedLine::theta`] for a turn of less than a quarter (along > 0).
    #[inline(always)]
    pub fn theta_within_quarter(&self, [across, along]: [f64; 2]) -> f64 {
        self.theta0 + atan_right(across, along)
    }
}

/// The cofactor matrix cof(M) = det(M) M⁻ᵀ, columns m₂ × m₃, m₃ × m₁, m₁ × m₂, and its
/// rate from Ṁ: (M a) × (M b) = cof(M) (a × b), and no inverse.
pub fn cofactors(m: &Mat3, m_dot: &Mat3) -> (Mat3, Mat3) {
    let (c1, c2, c3) = (m.column(0), m.column(1), m.column(2));
    let (d1, d2, d3) = (m_dot.column(0), m_dot.column(1), m_dot.column(2));
    let cof = Mat3::from_columns(&[c2.cross(&c3), c3.cross(&c1), c1.cross(&c2)]);
    let cof_dot = Mat3::from_columns(&[
        d2.cross(&c3) + c2.cross(&d3),
        d3.cross(&c1) + c3.cross(&d1),
        d1.cross(&c2) + c1.cross(&d2),
    ]);
    (cof, cof_dot)
}

/// (p, 1) × (q, 1).
fn join(p: [f64; 2], q: [f64; 2]) -> [f64; 3] {
    [p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]]
}

/// fdlibm's polynomial of atan(u) = u − u (s₁ + s₂) for |u| < 7/16.
const AT: [f64; 11] = [
    0.333_333_333_333_329_3,
    -0.199_999_999_998_764_83,
    0.142_857_142_725_034_66,
    -0.111_111_104_054_623_56,
    0.090_908_871_334_365_07,
    -0.076_918_762_050_448_3,
    0.066_610_731_373_875_31,
    -0.058_335_701_337_905_735,
    0.049_768_779_946_159_324,
    -0.036_531_572_744_216_916,
    0.016_285_820_115_365_782,
];

/// The low part of π/4 (π/4 = FRAC_PI_4 + this, to twice the precision).
const PI_4_LO: f64 = 3.061_616_997_868_383e-17;

/// atan(y / x) for x > 0, within 1.3 ulp of `atan2`: y/x folded into [0, 1] (by 1/r),
/// then about 1 (by (r − 1)/(r + 1)) into |u| ≤ tan(π/8), with one division and no
/// branch, then fdlibm's polynomial. The sampling loop's cost: glibc's atan saves and
/// restores the rounding mode, which stalls the loop around it.
#[inline(always)]
pub(crate) fn atan_right(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let a = y.abs();
    let swap = a > x;
    let (num, den) = if swap { (x, a) } else { (a, x) };
    // tan(π/8) = √2 − 1; the fold is exact wherever the cut falls.
    let far = num > (std::f64::consts::SQRT_2 - 1.0) * den;
    let (p, q) = if far {
        (num - den, num + den)
    } else {
        (num, den)
    };
    let u = p / q;
    let (z, w) = (u * u, u * u * u * u);
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    let (hi, lo) = if far {
        (FRAC_PI_4, PI_4_LO)
    } else {
        (0.0, 0.0)
    };
    let t = hi - ((u * (s1 + s2) - lo) - u);
    let t = if swap { FRAC_PI_2 - t } else { t };
    t.copysign(y)
}

#[cfg(test)]
mod tests {
    use super::atan_right;

    /// Within 1.5 ulp (and 2.3e-16 rad) of `atan2` over ratios from 1e-12 to 1e12.
    #[test]
    fn atan_right_is_atan2_to_the_last_bits() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut worst_ulp, mut worst_rad) = (0.0_f64, 0.0_f64);
        for _ in 0..200_000 {
            let y = (uniform() - 0.5) * 10f64.powf(uniform() * 24.0 - 12.0);
            let x = 10f64.powf(uniform() * 24.0 - 12.0);
            let (exact, fast) = (y.atan2(x), atan_right(y, x));
            let d = (exact - fast).abs();
            worst_rad = worst_rad.max(d);
            worst_ulp = worst_ulp.max(d / (exact.abs() * f64::EPSILON).max(f64::MIN_POSITIVE));
        }
        assert!(
            worst_ulp <= 1.5 && worst_rad <= 2.3e-16,
            "{worst_ulp} ulp, {worst_rad:e} rad"
        );
        for (y, x) in [
            (0.0, 1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (1e300, 1.0),
            (f64::INFINITY, 1.0),
        ] {
            assert_eq!(atan_right(y, x), y.atan2(x), "atan({y} / {x})");
        }
        assert!(atan_right(-0.0, 1.0).is_sign_negative());
    }
}

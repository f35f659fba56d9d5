//! Lines in the plan (docs/MATH.md, "Lines"): the two given points of each desired line
//! travel as points do, hᵢ(t) = G(t) x*ᵢ + βᵢ e(t), with βᵢ such that the initial
//! transfer lies on the initial line; the line at t is their join, given as (ρ, θ).

use crate::geometry::estimation::dehomogenize;
use crate::geometry::estimation::lines::{line_error, LineMatch};
use crate::geometry::linalg::{Mat3, Vec3};

/// A line of the plan: its ends' β and how its (ρ, θ) is oriented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedLine {
    /// β of the two desired points (0 for a line on the reference plane).
    pub beta: [f64; 2],
    /// The largest distance (px) of the line's points to the transferred line at t = 0
    /// ([`line_error`]); 0 for a line off the plane, which fixes its β instead.
    pub residual_px: f64,
    pub inlier: bool,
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
    /// The plan of a line under G0 and e0 (none for a plane or a rotation); `None` when
    /// its two points map to infinity or to one point at t = 0.
    pub(super) fn new(
        g0: &Mat3,
        epipole: Option<&Vec3>,
        line: &LineMatch,
        inlier: bool,
    ) -> Option<Self> {
        let l0 = line.initial_line();
        let xs = line.desired().map(|p| Vec3::new(p.x, p.y, 1.0));
        let beta = xs.map(|x| beta_on_initial_line(g0, epipole, &l0, &x));
        let residual_px = if epipole.is_some() {
            0.0
        } else {
            line_error(g0, line)
        };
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
            sign,
            theta0,
            direction0: (theta0.cos(), theta0.sin()),
        })
    }

    /// (ρ, θ) of the line through the ends p, q, with x cos θ + y sin θ = ρ, and
    /// (ρ̇, θ̇) from their velocities: θ continuous from θ(0) (it turns by less than π
    /// from where it began), ρ(0) ≥ 0. `None` where the ends meet.
    pub fn polar(
        &self,
        p: [f64; 2],
        q: [f64; 2],
        vp: [f64; 2],
        vq: [f64; 2],
    ) -> Option<([f64; 2], [f64; 2])> {
        // l = (p, 1) × (q, 1) and its derivative.
        let [a, b, c] = join(p, q);
        let da = vp[1] - vq[1];
        let db = vq[0] - vp[0];
        let dc = vp[0] * q[1] + p[0] * vq[1] - vp[1] * q[0] - p[1] * vq[0];
        let nn = a * a + b * b;
        let n = nn.sqrt();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        // One division for all the rates: 1/n and 1/n².
        let (inv_n, s) = (1.0 / n, self.sign);
        let inv_nn = inv_n * inv_n;
        // The turn of s (a, b) from (cos θ0, sin θ0), in (−π, π].
        let (c0, s0) = self.direction0;
        let (across, along) = (s * (c0 * b - s0 * a), s * (c0 * a + s0 * b));
        // Within a quarter turn (nearly always) atan of the ratio is atan2, and cheaper.
        let turned = if along > 0.0 {
            (across / along).atan()
        } else {
            across.atan2(along)
        };
        let theta = self.theta0 + turned;
        let rho = -s * c * inv_n;
        let dn = (a * da + b * db) * inv_n;
        let d_theta = (a * db - b * da) * inv_nn;
        let d_rho = -s * (dc * n - c * dn) * inv_nn;
        Some(([rho, theta], [d_rho, d_theta]))
    }
}

/// (p, 1) × (q, 1).
fn join(p: [f64; 2], q: [f64; 2]) -> [f64; 3] {
    [p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]]
}

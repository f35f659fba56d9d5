//! Keeping the target in view (docs/MATH.md, "Keeping the target in view"): any camera
//! path from the initial pose to F* imaged without a 3-D model, a certified check that
//! every point stays inside the image by a margin and in front of the camera for every t,
//! and the constrained planner that bends the optimal path until it does.
//!
//! For a pose (R, b/d*) the image of point i is, in the scale where G(1) = I,
//!
//! hᵢ = K (R yᵢ + γᵢ b/d*) + (1 − q) ρᵢ,  yᵢ = K⁻¹x*ᵢ,  γᵢ = n*ᵀyᵢ + βᵢ′,
//!
//! with βᵢ′ the βᵢ in the scale of the epipole K b0/d* and ρᵢ = (G(0) − K(R0 + b0 n*ᵀ/d*)K⁻¹) x*ᵢ
//! the fit residual of G0 (zero for exact data), so that hᵢ(0) is exactly the plan's image
//! at t = 0. hᵢ,₃ = Zᵢ/Z*ᵢ, the depth ratio: the point is in front when it is > 0.

// Index loops read as the sums of the formulas they compute.
#![allow(clippy::needless_range_loop)]

use std::sync::LazyLock;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};

use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::collineation::{CameraPose, InitialPose};
use crate::geometry::path::rotation::{exp_so3, skew};
use crate::geometry::times::{timing_q, timing_q_dot};

/// Deviation functions per coordinate: φⱼ(t) = 16 t²(1 − t)² Pⱼ(2t − 1), Pⱼ Legendre.
pub const BASIS: usize = 4;
/// Parameters of a path: per basis function, a rotation-vector and a b/d* deviation.
pub const PARAMS: usize = 6 * BASIS;
/// A point counts as in front while its depth ratio Zᵢ/Z*ᵢ is at least this.
pub const MIN_DEPTH_RATIO: f64 = 1e-3;
/// The planner's iteration limit.
pub const MAX_ITERATIONS: usize = 60;
/// Evaluations the certified check may take before it gives up (then: not certified).
const MAX_EVALUATIONS: usize = 200_000;
/// The check's largest and smallest steps in t.
const MAX_STEP: f64 = 1.0 / 128.0;
const MIN_STEP: f64 = 1e-9;
/// Pixels the planner keeps beyond the margin at its linearization times, so that the
/// path between them stays inside too.
const SAFETY_PX: f64 = 0.5;
/// The fraction of the image's smaller side within which a border function enters the QP.
const WINDOW: f64 = 0.08;

/// The camera and the points of a plan, enough to image any camera path.
#[derive(Debug, Clone)]
pub struct Imaging {
    k: Mat3,
    r0: Vec3,
    b0: Vec3,
    points: Vec<Imaged>,
}

#[derive(Debug, Clone, Copy)]
struct Imaged {
    y: Vec3,
    gain: f64,
    residual: Vec3,
}

/// One point of one pose: pixel position, its rate, depth ratio and its rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImagePoint {
    pub s: [f64; 2],
    pub v: [f64; 2],
    pub depth: f64,
    pub depth_rate: f64,
}

impl ImagePoint {
    /// The image of a point given homogeneous, h and ḣ: s = (h₁, h₂)/h₃ and
    /// ṡ = (ḣ₁,₂ − s ḣ₃)/h₃.
    #[inline(always)]
    pub fn of(h: &Vec3, h_dot: &Vec3) -> Self {
        let iz = 1.0 / h.z;
        let (x, y) = (h.x * iz, h.y * iz);
        ImagePoint {
            s: [x, y],
            v: [(h_dot.x - x * h_dot.z) * iz, (h_dot.y - y * h_dot.z) * iz],
            depth: h.z,
            depth_rate: h_dot.z,
        }
    }
}

impl Imaging {
    /// From a plan with a decomposition: K, the initial pose, G(0) (scale G(1) = I), the
    /// desired points (homogeneous), βᵢ and the epipole βᵢ goes with (none: βᵢ = 0).
    pub fn new(
        k: &Intrinsics,
        pose: &InitialPose,
        g_initial: &Mat3,
        desired_h: &[Vec3],
        beta: &[f64],
        epipole: Option<Vec3>,
    ) -> Self {
        let (km, k_inv) = (*k.matrix(), *k.inverse());
        let normal = pose.normal.unwrap_or_else(Vec3::zeros);
        let model = km * (exp_so3(&pose.rotation) + pose.translation * normal.transpose()) * k_inv;
        let residual = g_initial - model;
        // βᵢ e0 = βᵢ′ K b0/d*: the scale of the epipole the βᵢ were fitted with.
        let kb0 = km * pose.translation;
        let scale = match epipole {
            Some(e) if kb0.norm_squared() > 0.0 => e.dot(&kb0) / kb0.norm_squared(),
            _ => 0.0,
        };
        let points = desired_h
            .iter()
            .zip(beta)
            .map(|(x, &b)| {
                let y = k_inv * x;
                Imaged {
                    y,
                    gain: normal.dot(&y) + b * scale,
                    residual: residual * x,
                }
            })
            .collect();
        Self {
            k: km,
            r0: pose.rotation,
            b0: pose.translation,
            points,
        }
    }

    pub fn point_count(&self) -> usize {
        self.points.len()
    }

    /// The optimal path: the geodesic with the timing of the paper, no deviation.
    pub fn optimal(&self) -> CameraPath {
        CameraPath {
            r0: self.r0,
            b0: self.b0,
            coeffs: [0.0; PARAMS],
        }
    }

    /// Point `i` at the pose `p`, homogeneous: h (its third coordinate the depth ratio)
    /// and ḣ per unit t.
    #[inline]
    pub fn homogeneous(&self, p: &Pose, i: usize) -> (Vec3, Vec3) {
        let pt = &self.points[i];
        let ry = p.rotation * pt.y;
        let h = self.k * (ry + p.b * pt.gain) + pt.residual * p.u;
        let h_dot = self.k * (p.omega.cross(&ry) + p.b_dot * pt.gain) + pt.residual * p.u_dot;
        (h, h_dot)
    }

    /// Point `i` at the pose `p` (rates per unit t).
    pub fn image(&self, p: &Pose, i: usize) -> ImagePoint {
        let (h, h_dot) = self.homogeneous(p, i);
        ImagePoint::of(&h, &h_dot)
    }
}

/// A camera pose on a path and its rates: R = e^\[r\], b/d*, the spatial angular velocity
/// ω (Ṙ = \[ω\] R), ḃ/d*, and u = 1 − q(t) with its rate (for the fit residual).
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    pub r: Vec3,
    pub rotation: Mat3,
    pub b: Vec3,
    pub omega: Vec3,
    pub b_dot: Vec3,
    pub u: f64,
    pub u_dot: f64,
}

/// A camera path from the initial pose (t = 0) to F* (t = 1):
///
/// r(t) = (1 − q) r0 + Σⱼ φⱼ(t) aⱼ,  b(t)/d* = (1 − q) b0/d* + Σⱼ φⱼ(t) cⱼ,  R(t) = e^[r(t)],
///
/// q the paper's timing, φⱼ deviations that vanish with their first derivatives at both
/// ends. All deviations zero is the optimal path.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPath {
    r0: Vec3,
    b0: Vec3,
    /// [a₀, c₀, a₁, c₁, …], three numbers each.
    coeffs: [f64; PARAMS],
}

/// φⱼ and its first two derivatives at t.
fn basis(t: f64) -> [[f64; 3]; BASIS] {
    let x = 2.0 * t - 1.0;
    let w = 16.0 * t * t * (1.0 - t) * (1.0 - t);
    let w1 = 32.0 * t * (1.0 - t) * (1.0 - 2.0 * t);
    let w2 = 32.0 * (1.0 - 6.0 * t + 6.0 * t * t);
    // Legendre polynomials in x and their derivatives in x.
    let p = [
        1.0,
        x,
        0.5 * (3.0 * x * x - 1.0),
        0.5 * (5.0 * x * x * x - 3.0 * x),
    ];
    let p1 = [0.0, 1.0, 3.0 * x, 0.5 * (15.0 * x * x - 3.0)];
    let p2 = [0.0, 0.0, 3.0, 15.0 * x];
    let mut out = [[0.0; 3]; BASIS];
    for j in 0..BASIS {
        // d/dt = 2 d/dx.
        out[j] = [
            w * p[j],
            w1 * p[j] + 2.0 * w * p1[j],
            w2 * p[j] + 4.0 * w1 * p1[j] + 4.0 * w * p2[j],
        ];
    }
    out
}

/// The left Jacobian of SO(3): ω = J(r) ṙ for R = e^\[r\].
fn left_jacobian(r: &Vec3) -> Mat3 {
    let th = r.norm();
    let (a, b) = if th < 1e-4 {
        let t2 = th * th;
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        (
            (1.0 - th.cos()) / (th * th),
            (th - th.sin()) / (th * th * th),
        )
    };
    let s = skew(r);
    Mat3::identity() + s * a + s * s * b
}

impl CameraPath {
    fn deviation(&self, j: usize, translation: bool) -> Vec3 {
        let o = 6 * j + if translation { 3 } else { 0 };
        Vec3::new(self.coeffs[o], self.coeffs[o + 1], self.coeffs[o + 2])
    }

    /// The pose and its rates at t (per unit t).
    pub fn pose(&self, t: f64) -> Pose {
        let (q, q_dot) = (timing_q(t), timing_q_dot(t));
        let u = 1.0 - q;
        let (mut r, mut r_dot) = (self.r0 * u, self.r0 * -q_dot);
        let (mut b, mut b_dot) = (self.b0 * u, self.b0 * -q_dot);
        for (j, phi) in basis(t).iter().enumerate() {
            let (a, c) = (self.deviation(j, false), self.deviation(j, true));
            r += a * phi[0];
            r_dot += a * phi[1];
            b += c * phi[0];
            b_dot += c * phi[1];
        }
        Pose {
            r,
            rotation: exp_so3(&r),
            b,
            omega: left_jacobian(&r) * r_dot,
            b_dot,
            u,
            u_dot: -q_dot,
        }
    }

    /// The pose at t as the answers give it: rotation vector, b/d*, centre −Rᵀb/d*.
    pub fn camera_pose(&self, t: f64) -> CameraPose {
        let p = self.pose(t);
        CameraPose {
            rotation: p.r,
            translation: p.b,
            centre: -(p.rotation.transpose() * p.b),
        }
    }

    /// The paper's criterion, the acceleration energy J = ∫₀¹ ‖r̈‖² + ‖b̈/d*‖² dt. The
    /// optimal path's is 12 (‖r0‖² + ‖b0/d*‖²); the deviations add a positive
    /// quadratic form (their cross terms with q̈ integrate to zero).
    pub fn cost(&self) -> f64 {
        let gram = &*GRAM;
        let mut extra = 0.0;
        for j in 0..BASIS {
            for k in 0..BASIS {
                for c in 0..6 {
                    extra += gram[j][k] * self.coeffs[6 * j + c] * self.coeffs[6 * k + c];
                }
            }
        }
        self.optimal_cost() + extra
    }

    pub fn optimal_cost(&self) -> f64 {
        12.0 * (self.r0.norm_squared() + self.b0.norm_squared())
    }
}

/// The Gram matrix of the deviations' second derivatives: a constant, computed once.
static GRAM: LazyLock<[[f64; BASIS]; BASIS]> = LazyLock::new(gram);

/// ∫₀¹ φⱼ″ φₖ″ dt by Simpson's rule on 256 intervals (the integrand is a polynomial of
/// degree ≤ 10: the rule's error is below 1e-9 of the entries).
fn gram() -> [[f64; BASIS]; BASIS] {
    const N: usize = 256;
    let mut g = [[0.0; BASIS]; BASIS];
    for s in 0..=N {
        let t = s as f64 / N as f64;
        let w = if s == 0 || s == N {
            1.0
        } else if s % 2 == 1 {
            4.0
        } else {
            2.0
        } / (3.0 * N as f64);
        let b = basis(t);
        for j in 0..BASIS {
            for k in 0..BASIS {
                g[j][k] += w * b[j][2] * b[k][2];
            }
        }
    }
    g
}

/// What the certified check found over t in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Certificate {
    /// Smallest distance of a point to the image border, in pixels (negative: outside).
    pub min_margin_px: f64,
    /// Smallest depth ratio Zᵢ/Z*ᵢ.
    pub min_depth: f64,
    /// Where the smallest slack (margin − m, in pixels) was found.
    pub worst_t: f64,
    pub worst_point: usize,
    /// True when every point stays at least `margin` px inside and in front for every t.
    pub inside: bool,
    pub evaluations: usize,
}

/// The border functions of one point: the smallest of x − m, W − m − x, y − m, H − m − y.
fn slack(s: [f64; 2], size: [f64; 2], margin: f64) -> f64 {
    (s[0] - margin)
        .min(size[0] - margin - s[0])
        .min(s[1] - margin)
        .min(size[1] - margin - s[1])
}

/// Certify that `path` keeps every point `margin` px inside `size` and in front, for every
/// t in [0, 1], by evaluation with a bound on the motion between evaluations: from t the
/// check steps by Δt = dᵢ / (4 vᵢ) for the smallest over the points, dᵢ the distance of
/// point i to the margin's border (or of its depth to [`MIN_DEPTH_RATIO`]) and vᵢ its speed,
/// and takes the step only if no speed more than doubled over it; the motion within the
/// step is then at most dᵢ, so no crossing is missed between evaluations. At `deadline`
/// it stops uncertified (`inside` false), and its caller gives up.
pub fn certify(
    imaging: &Imaging,
    path: &CameraPath,
    size: [f64; 2],
    margin: f64,
    deadline: Deadline,
) -> Certificate {
    let n = imaging.point_count();
    let eval = |t: f64, out: &mut Vec<ImagePoint>| {
        out.clear();
        let pose = path.pose(t);
        out.extend((0..n).map(|i| imaging.image(&pose, i)));
    };
    let (mut here, mut there) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut c = Certificate {
        min_margin_px: f64::INFINITY,
        min_depth: f64::INFINITY,
        worst_t: 0.0,
        worst_point: 0,
        inside: true,
        evaluations: 0,
    };
    let mut worst_slack = f64::INFINITY;
    let mut note = |t: f64, pts: &[ImagePoint], c: &mut Certificate| {
        c.evaluations += 1;
        for (i, p) in pts.iter().enumerate() {
            let m = slack(p.s, size, 0.0);
            let sl = if p.depth > MIN_DEPTH_RATIO && m.is_finite() {
                m - margin
            } else {
                f64::NEG_INFINITY
            };
            c.min_margin_px =
                c.min_margin_px
                    .min(if p.depth > 0.0 { m } else { f64::NEG_INFINITY });
            c.min_depth = c.min_depth.min(p.depth);
            if sl < worst_slack {
                worst_slack = sl;
                c.worst_t = t;
                c.worst_point = i;
            }
            if sl.is_nan() || sl < 0.0 {
                c.inside = false;
            }
        }
    };
    let mut t = 0.0;
    eval(t, &mut here);
    note(t, &here, &mut c);
    while t < 1.0 {
        if c.evaluations >= MAX_EVALUATIONS || deadline.passed() {
            c.inside = false;
            break;
        }
        let mut step = MAX_STEP;
        for p in &here {
            let speed = p.v[0].hypot(p.v[1]);
            let d = slack(p.s, size, margin).abs();
            if speed > 0.0 {
                step = step.min(d / (4.0 * speed));
            }
            if p.depth_rate != 0.0 {
                step = step.min((p.depth - MIN_DEPTH_RATIO).abs() / (4.0 * p.depth_rate.abs()));
            }
        }
        let mut step = step.max(MIN_STEP).min(1.0 - t);
        loop {
            eval(t + step, &mut there);
            let doubled = here.iter().zip(&there).any(|(a, b)| {
                b.v[0].hypot(b.v[1]) > 2.0 * a.v[0].hypot(a.v[1]) + 1e-9
                    || b.depth_rate.abs() > 2.0 * a.depth_rate.abs() + 1e-12
            });
            if !doubled || step <= MIN_STEP {
                break;
            }
            step = (0.5 * step).max(MIN_STEP);
            c.evaluations += 1;
        }
        t = if 1.0 - t <= step { 1.0 } else { t + step };
        std::mem::swap(&mut here, &mut there);
        note(t, &here, &mut c);
    }
    c
}

/// The answer of the constrained planner.
#[derive(Debug, Clone, PartialEq)]
pub struct InView {
    pub path: CameraPath,
    pub certificate: Certificate,
    /// Whether the path differs from the optimal one.
    pub active: bool,
    pub cost: f64,
    pub optimal_cost: f64,
    pub iterations: usize,
}

/// The constrained planner: the optimal path when it stays in view (certified), else the
/// path of least cost found by sequential quadratic programming over the deviations
/// (each step a QP solved by Clarabel: the cost is exactly quadratic in the deviations,
/// the border functions are linearized at a set of times that grows with the worst
/// times the certified check finds, in a trust region), accepted only once certified.
pub fn keep_in_view(
    imaging: &Imaging,
    size: [f64; 2],
    margin: f64,
    deadline: Deadline,
) -> Result<InView> {
    let optimal = imaging.optimal();
    let optimal_cost = optimal.optimal_cost();
    // The ends are the two images: no path can do better there.
    let mut violations = Vec::new();
    for (t, which) in [(1.0, "desired"), (0.0, "initial")] {
        let pose = optimal.pose(t);
        let bad: Vec<usize> = (0..imaging.point_count())
            .filter(|&i| {
                let sl = slack(imaging.image(&pose, i).s, size, margin);
                sl.is_nan() || sl < 0.0
            })
            .collect();
        if !bad.is_empty() {
            violations.push(format!("in the {which} image points {bad:?}"));
        }
    }
    if !violations.is_empty() {
        return Err(GeometryError::invalid(
            "keep_in_view",
            format!(
                "the images already violate the margin of {margin} px ({}): lower margin_px, \
                 or track other points",
                violations.join("; ")
            ),
        ));
    }
    let cert = certify(imaging, &optimal, size, margin, deadline);
    deadline.check()?;
    if cert.inside {
        return Ok(InView {
            path: optimal,
            certificate: cert,
            active: false,
            cost: optimal_cost,
            optimal_cost,
            iterations: 0,
        });
    }
    let mut times: Vec<f64> = (1..48).map(|k| k as f64 / 48.0).collect();
    times.push(cert.worst_t);
    let mut current = optimal.clone();
    let mut current_cert = cert;
    let mut best: Option<(CameraPath, Certificate)> = None;
    let mut radius = 0.5;
    let merit = |p: &CameraPath, c: &Certificate| {
        p.cost()
            + 1e3 * (margin - c.min_margin_px).max(0.0)
            + if c.min_depth > MIN_DEPTH_RATIO {
                0.0
            } else {
                1e6
            }
    };
    let mut iterations = 0;
    for _ in 0..MAX_ITERATIONS {
        deadline.check()?;
        iterations += 1;
        let step = qp_step(imaging, &current, &times, size, margin, radius, deadline);
        deadline.check()?;
        let Some(step) = step else {
            radius *= 0.5;
            continue;
        };
        let mut next = current.clone();
        for (c, d) in next.coeffs.iter_mut().zip(&step) {
            *c += d;
        }
        let next_cert = certify(imaging, &next, size, margin, deadline);
        deadline.check()?;
        let step_norm = step.iter().map(|d| d * d).sum::<f64>().sqrt();
        let before = merit(&current, &current_cert);
        let after = merit(&next, &next_cert);
        if after < before {
            // Converged: a certified path whose cost no longer moves.
            let settled = next_cert.inside && before - after < 1e-7 * optimal_cost.max(1e-12);
            current = next;
            current_cert = next_cert;
            radius = (radius * 1.5).min(4.0);
            if current_cert.inside && best.as_ref().is_none_or(|(b, _)| current.cost() < b.cost()) {
                best = Some((current.clone(), current_cert));
            }
            if settled {
                break;
            }
        } else {
            radius *= 0.5;
        }
        if !current_cert.inside
            && times
                .iter()
                .all(|&t| (t - current_cert.worst_t).abs() > 1e-6)
        {
            times.push(current_cert.worst_t);
        }
        if best.is_some() && (step_norm < 1e-7 || radius < 1e-4) {
            break;
        }
        if radius < 1e-9 {
            break;
        }
    }
    match best {
        Some((path, certificate)) => Ok(InView {
            cost: path.cost(),
            path,
            certificate,
            active: true,
            optimal_cost,
            iterations,
        }),
        None => Err(GeometryError::invalid(
            "keep_in_view",
            format!(
                "no path keeps every point {margin} px inside within {MAX_ITERATIONS} iterations: \
                 the best reached a margin of {:.3} px (lower margin_px, or plan through an \
                 intermediate desired image)",
                current_cert.min_margin_px
            ),
        )),
    }
}

/// One SQP step: the deviation change Δ (|Δₖ| ≤ `radius`) minimizing the cost of the
/// path plus a penalty on one slack σ ≥ 0, subject to gᵢ(t) + ∇gᵢ(t)·Δ + σ ≥ SAFETY_PX
/// for the border functions of every point at every time, and the depth the same way.
fn qp_step(
    imaging: &Imaging,
    path: &CameraPath,
    times: &[f64],
    size: [f64; 2],
    margin: f64,
    radius: f64,
    deadline: Deadline,
) -> Option<[f64; PARAMS]> {
    const H: f64 = 1e-6;
    const SLACK_PENALTY: f64 = 1e4;
    let n = imaging.point_count();
    // Only the border functions near their bound: the others cannot become active within
    // one step, and every row costs the QP's factorization.
    let window = WINDOW * size[0].min(size[1]);
    // Rows: (value, gradient).
    let mut rows: Vec<(f64, [f64; PARAMS])> = Vec::new();
    let borders = |p: &ImagePoint| -> [f64; 5] {
        [
            p.s[0] - margin,
            size[0] - margin - p.s[0],
            p.s[1] - margin,
            size[1] - margin - p.s[1],
            // Depth in "pixels": a ratio of 0.1 weighs as 100 px.
            1e3 * (p.depth - 10.0 * MIN_DEPTH_RATIO),
        ]
    };
    for &t in times {
        if deadline.passed() {
            return None;
        }
        let pose = path.pose(t);
        let base: Vec<[f64; 5]> = (0..n).map(|i| borders(&imaging.image(&pose, i))).collect();
        let mut grads = vec![[[0.0; PARAMS]; 5]; n];
        let mut any = vec![[false; 5]; n];
        for i in 0..n {
            for b in 0..5 {
                any[i][b] = base[i][b] < window;
            }
        }
        if !any.iter().flatten().any(|&a| a) {
            continue;
        }
        for k in 0..PARAMS {
            let mut moved = path.clone();
            moved.coeffs[k] += H;
            let pose = moved.pose(t);
            for i in 0..n {
                if !any[i].iter().any(|&a| a) {
                    continue;
                }
                let g = borders(&imaging.image(&pose, i));
                for b in 0..5 {
                    grads[i][b][k] = (g[b] - base[i][b]) / H;
                }
            }
        }
        for i in 0..n {
            for b in 0..5 {
                if any[i][b] && base[i][b].is_finite() && grads[i][b].iter().all(|v| v.is_finite())
                {
                    rows.push((base[i][b], grads[i][b]));
                }
            }
        }
    }
    // Variables x = [Δ, σ]. ½xᵀPx + qᵀx with P = 2 G ⊗ I₆ (the cost's quadratic form).
    let nv = PARAMS + 1;
    let gram = &*GRAM;
    let mut p_dense = vec![vec![0.0; nv]; nv];
    let mut q = vec![0.0; nv];
    for j in 0..BASIS {
        for k in 0..BASIS {
            for c in 0..6 {
                p_dense[6 * j + c][6 * k + c] = 2.0 * gram[j][k];
                q[6 * j + c] += 2.0 * gram[j][k] * path.coeffs[6 * k + c];
            }
        }
    }
    q[PARAMS] = SLACK_PENALTY;
    // Constraints A x ≤ b: −∇g·Δ − σ ≤ g − SAFETY; ±Δₖ ≤ radius; −σ ≤ 0.
    let mut a_dense: Vec<Vec<f64>> = Vec::with_capacity(rows.len() + 2 * PARAMS + 1);
    let mut b = Vec::with_capacity(a_dense.capacity());
    for (g, grad) in &rows {
        let mut row: Vec<f64> = grad.iter().map(|v| -v).collect();
        row.push(-1.0);
        a_dense.push(row);
        b.push(g - SAFETY_PX);
    }
    for k in 0..PARAMS {
        for sign in [1.0, -1.0] {
            let mut row = vec![0.0; nv];
            row[k] = sign;
            a_dense.push(row);
            b.push(radius);
        }
    }
    let mut row = vec![0.0; nv];
    row[PARAMS] = -1.0;
    a_dense.push(row);
    b.push(0.0);
    let p = upper_csc(&p_dense);
    let a = dense_csc(&a_dense, nv);
    let cones = [NonnegativeConeT(b.len())];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 100,
        // Clarabel's own clock: a large QP stops at the request's deadline too.
        time_limit: deadline
            .remaining()
            .map_or(f64::INFINITY, |d| d.as_secs_f64()),
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let mut step = [0.0; PARAMS];
    step.copy_from_slice(&solver.solution.x[..PARAMS]);
    step.iter().all(|v| v.is_finite()).then_some(step)
}

/// The upper triangle of a symmetric matrix, column by column.
fn upper_csc(m: &[Vec<f64>]) -> CscMatrix<f64> {
    let n = m.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for (i, row) in m.iter().enumerate().take(j + 1) {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// A dense row-major matrix with `cols` columns as CSC.
fn dense_csc(rows: &[Vec<f64>], cols: usize) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..cols {
        for (i, row) in rows.iter().enumerate() {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), cols, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deviations_vanish_with_their_rates_at_both_ends() {
        for t in [0.0, 1.0] {
            for phi in basis(t) {
                assert!(phi[0].abs() < 1e-15 && phi[1].abs() < 1e-15, "{t} {phi:?}");
            }
        }
    }

    #[test]
    fn the_second_derivatives_match_finite_differences() {
        let h = 1e-5;
        for t in [0.1, 0.37, 0.5, 0.9] {
            let (a, b, c) = (basis(t - h), basis(t), basis(t + h));
            for j in 0..BASIS {
                let d1 = (c[j][0] - a[j][0]) / (2.0 * h);
                let d2 = (c[j][0] - 2.0 * b[j][0] + a[j][0]) / (h * h);
                assert!((d1 - b[j][1]).abs() < 1e-6, "{t} {j}");
                assert!((d2 - b[j][2]).abs() < 1e-3, "{t} {j}");
            }
        }
    }

    #[test]
    fn the_angular_velocity_is_that_of_the_rotation() {
        let mut path = CameraPath {
            r0: Vec3::new(0.3, -1.2, 0.8),
            b0: Vec3::new(0.1, 0.2, -0.3),
            coeffs: [0.0; PARAMS],
        };
        path.coeffs[0] = 0.4;
        path.coeffs[7] = -0.3;
        let (t, h) = (0.3, 1e-6);
        let p = path.pose(t);
        let r_dot = (exp_so3(&path.pose(t + h).r) - exp_so3(&path.pose(t - h).r)) / (2.0 * h);
        let omega = r_dot * p.rotation.transpose();
        let w = Vec3::new(omega[(2, 1)], omega[(0, 2)], omega[(1, 0)]);
        assert!((w - p.omega).norm() < 1e-6, "{w} {}", p.omega);
    }
}

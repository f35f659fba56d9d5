//! The optimal collineation path (Sections 3–5 of the paper), in the one formulation of
//! docs/MATH.md that covers all three cases:
//!
//! G(0) = G0/λ = M + Φ0,  G(t) = M^(1−q(t)) + (1 − q(t)) Φ0,
//! Ġ(t) = −q̇(t) (log(M) M^(1−q(t)) + Φ0).
//!
//! M = K R0 K⁻¹ is the part similar to a rotation and Φ0 = K (b0/d*) n*ᵀ K⁻¹ = e0 m*ᵀ the
//! rank-one part. For an input that is only nearly of its class, Φ0 also carries the fit
//! residual G(0) − M − e0 m*ᵀ, so that G(0) is reproduced and G(1) = I exactly.

use smallvec::{smallvec, SmallVec};

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{all_finite, Mat3, PointArray, Vec3};
use crate::geometry::path::decomposition::{decompose, Decomposition, Evidence};
use crate::geometry::path::rotation::{
    direction_undetermined, exp_so3, log_so3, nearest_rotation, SimilarRotation,
};
use crate::geometry::times::{timing_q, timing_q_dot};
use crate::geometry::warning::Warning;

/// Smallest accepted σ_min/σ_max of G0.
pub const MIN_RELATIVE_CONDITION: f64 = 1e-12;

/// A finite, invertible initial collineation G0 (any scale and sign).
///
/// G0 is kept divided by the power of two (`2^unit_exponent`) that brings its largest
/// entry into [1, 2). Dividing by a power of two is exact, so the plan of an ordinary G0
/// is the same to the last digit; but a G0 given as 10³⁰⁰ · H or 10⁻³⁰⁰ · H (docs/API.md:
/// "any scale") would otherwise overflow or underflow its determinant and singular
/// values, and be refused as singular. The power of two goes back into λ
/// ([`CollineationPath::scale`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialCollineation {
    matrix: Mat3,
    unit_exponent: i32,
}

/// x · 2^e, in two steps so that neither power of two leaves the range of a double.
fn times_power_of_two(x: f64, e: i32) -> f64 {
    let half = e / 2;
    x * 2f64.powi(half) * 2f64.powi(e - half)
}

impl InitialCollineation {
    pub fn new(g0: Mat3) -> Result<Self> {
        if !all_finite(&g0) {
            return Err(GeometryError::invalid(
                "g0",
                "every entry must be a finite number",
            ));
        }
        let largest = g0.amax();
        let unit_exponent = if largest > 0.0 {
            largest.log2().floor() as i32
        } else {
            0
        };
        let g0 = g0.map(|x| times_power_of_two(x, -unit_exponent));
        let s = g0.singular_values();
        let (max, min) = (s.max(), s.min());
        // Entries are finite, so are the singular values; a zero matrix has max = 0.
        let relative = if max > 0.0 { min / max } else { 0.0 };
        if relative <= MIN_RELATIVE_CONDITION {
            return Err(GeometryError::degenerate(
                "g0",
                format!(
                    "is singular or nearly so (σ_min/σ_max = {:.3e}, below {MIN_RELATIVE_CONDITION:e}); \
                     a collineation between two views of a plane is invertible",
                    relative
                ),
            ));
        }
        Ok(Self {
            matrix: g0,
            unit_exponent,
        })
    }

    /// G0 / 2^unit_exponent, with its largest entry in [1, 2).
    pub fn matrix(&self) -> &Mat3 {
        &self.matrix
    }

    /// λ of [`Self::matrix`] turned into λ of G0 as given.
    fn in_given_scale(&self, scale: f64) -> f64 {
        times_power_of_two(scale, self.unit_exponent)
    }
}

/// The motion class asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MotionRequest {
    #[default]
    Auto,
    Rotation,
    Translation,
    General,
}

/// The motion class resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// G0 ∝ I: the camera is already there.
    None,
    Rotation,
    Translation,
    General,
}

impl Motion {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Rotation => "rotation",
            Self::Translation => "translation",
            Self::General => "general",
        }
    }
}

/// Outside information for choosing among decomposition candidates.
#[derive(Debug, Clone, Default)]
pub struct SelectionHints<'a> {
    /// The caller's rough n* in F*.
    pub normal: Option<Vec3>,
    /// The epipole in the initial image (homogeneous pixels, any scale).
    pub epipole: Option<Vec3>,
    /// Reference points in the desired image (homogeneous pixels) for the visibility test.
    pub desired_points: &'a [Vec3],
    /// Matches (desired, initial; homogeneous pixels) on the plane or off it, when known:
    /// with the epipole they give the sign of G0's scale.
    pub matched: (&'a [Vec3], &'a [Vec3]),
    /// The pixel F (x0ᵀ F x* = 0) G0 was built on, for a virtual plane of the data: its
    /// relative pose is the camera's.
    pub fundamental: Option<Mat3>,
}

/// G(t) and Ġ(t) at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    pub t: f64,
    pub q: f64,
    pub g: Mat3,
    pub g_dot: Mat3,
}

impl PathSample {
    /// Whether every number of the sample is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.g) && all_finite(&self.g_dot)
    }
}

/// The planned camera pose at t, in F* and units of d*.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Rotation vector of R(t) = R0^(1−q).
    pub rotation: Vec3,
    /// b(t)/d* = (1 − q) b0/d*.
    pub translation: Vec3,
    /// Camera centre −R(t)ᵀ b(t)/d*.
    pub centre: Vec3,
}

impl CameraPose {
    /// Whether every number of the pose is finite.
    pub fn is_finite(&self) -> bool {
        [self.rotation, self.translation, self.centre]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// The physical parameters of the initial displacement, known when K is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialPose {
    /// Rotation vector of R0.
    pub rotation: Vec3,
    /// b0/d*.
    pub translation: Vec3,
    /// n* (unit), when the motion has a translation.
    pub normal: Option<Vec3>,
}

/// The optimal path of the collineation for one G0.
#[derive(Debug, Clone, PartialEq)]
pub struct CollineationPath {
    motion: Motion,
    scale: f64,
    g_initial: Mat3,
    rotation: SimilarRotation,
    log_m: Mat3,
    phi0: Mat3,
    epipole: Option<Vec3>,
    decomposition: Option<Decomposition>,
    pose: Option<InitialPose>,
    fit_residual: f64,
    warnings: Vec<Warning>,
}

/// Within this angle of π a rotation is read in the calibrated frame when K is given:
/// Proposition 1 divides by sin φ and, from a pixel collineation, keeps about
/// 1e-16 · cond(M) / sin φ of accuracy: G(t) off by 2.8e-7 (relative) at π − 1e-3 and
/// 1.3e-4 at π − 1e-6 from an exact G0 (`swept_displacements_for_every_motion_request`).
pub const CALIBRATED_NEAR_PI: f64 = 0.02;

/// Decide the motion class of G0 without K (docs/MATH.md, `motion = auto`): `Some(class)`,
/// or `None` when G0 is neither ∝ I, nor a pure translation, nor a pure rotation within
/// `tol` (then only K can make it a general motion).
pub fn classify(g0: &InitialCollineation, tol: f64) -> Option<Motion> {
    let g = balanced(g0.matrix());
    let gn = g / g.determinant().cbrt();
    if (gn - Mat3::identity()).norm() / 3f64.sqrt() <= tol {
        return Some(Motion::None);
    }
    let (alpha, rank_one_residual) = translation_scale(&gn);
    // A half-turn is also "identity plus rank one", with det G(0) < 0: not a translation.
    if rank_one_residual <= tol && (gn / alpha).determinant() > 0.0 {
        return Some(Motion::Translation);
    }
    // Similar to a rotation: every eigenvalue of G0/∛det G0 on the unit circle (first
    // order in a translation), and M rebuilt from its Rodrigues form.
    let on_circle = gn
        .complex_eigenvalues()
        .iter()
        .all(|l| (l.norm() - 1.0).abs() <= tol);
    if !on_circle {
        return None;
    }
    match SimilarRotation::from_collineation(&gn) {
        Ok(r) if (gn - r.power(1.0)).norm() / gn.norm() <= tol => Some(Motion::Rotation),
        // An exact half-turn is still a rotation; splitting it will ask for K.
        Err(_) if half_turn_like(&gn, tol) => Some(Motion::Rotation),
        _ => None,
    }
}

/// D G D⁻¹ with D = diag(1, 1, c) chosen so that the translation column and the
/// projective row have equal size. A pixel collineation K H K⁻¹ has entries from ~1/f to
/// ~f; relative tolerances are meaningful only after this balancing, and every motion
/// class is invariant under it.
pub fn balanced(g: &Mat3) -> Mat3 {
    let a = g[(0, 2)].hypot(g[(1, 2)]);
    let b = g[(2, 0)].hypot(g[(2, 1)]);
    let c = if a > 0.0 && b > 0.0 {
        (a / b).sqrt().clamp(1e-8, 1e8)
    } else {
        1.0
    };
    let mut out = *g;
    for i in 0..2 {
        out[(i, 2)] /= c;
        out[(2, i)] *= c;
    }
    out
}

/// M² = I with tr M = −1: the collineation of a rotation by π.
fn half_turn_like(m: &Mat3, tol: f64) -> bool {
    (m * m - Mat3::identity()).norm() / 3f64.sqrt() <= tol && (m.trace() + 1.0).abs() <= tol * 3.0
}

/// Real roots (and the real part of a complex pair) of a x³ + b x² + c x + d, the real
/// roots polished by Newton's method (the real part of a pair, a double root that noise
/// split, has no root nearby for Newton to converge to: it stays as it is).
fn cubic_roots(a: f64, b: f64, c: f64, d: f64) -> Roots {
    let shift = b / (3.0 * a);
    let p = (3.0 * a * c - b * b) / (3.0 * a * a);
    let q = (2.0 * b * b * b - 9.0 * a * b * c + 27.0 * a * a * d) / (27.0 * a * a * a);
    let disc = q * q / 4.0 + p * p * p / 27.0;
    // Polishing corrects rounding, never more: near a double root f' → 0 and a full
    // Newton step can jump to another root (a near-identity G0 lands on −1/2).
    let polish = |y: f64| {
        let f = |x: f64| ((a * x + b) * x + c) * x + d;
        let mut x = y - shift;
        for _ in 0..3 {
            let df = (3.0 * a * x + 2.0 * b) * x + c;
            let step = f(x) / df;
            if !step.is_finite() || step.abs() > 1e-6 * (1.0 + x.abs()) {
                break;
            }
            if f(x - step).abs() >= f(x).abs() {
                break;
            }
            x -= step;
        }
        x
    };
    if disc <= 0.0 && p < 0.0 {
        let m = 2.0 * (-p / 3.0).sqrt();
        let theta = ((3.0 * q / (p * m)).clamp(-1.0, 1.0)).acos() / 3.0;
        (0..3)
            .map(|k| polish(m * (theta - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos()))
            .collect()
    } else {
        let s = disc.max(0.0).sqrt();
        let y = (-q / 2.0 + s).cbrt() + (-q / 2.0 - s).cbrt();
        smallvec![polish(y), -y / 2.0 - shift]
    }
}

/// The real roots of a cubic: at most three, kept inline (no allocation).
pub type Roots = SmallVec<[f64; 3]>;

/// The real roots of eq. (19), 2α³ − T0α² + D0 = 0 (real parts where noise made a pair complex).
pub fn eq19_roots(g0: &Mat3) -> Roots {
    cubic_roots(2.0, -g0.trace(), 0.0, g0.determinant())
}

/// The sign of G0's scale: h = K⁻¹G0K is s (R + t nᵀ/d), and a point of the plane has
/// (R + t nᵀ/d) x* = (Z0/Z*) x0 with Z0/Z* > 0, so the plane's points `rays` (K⁻¹x*)
/// give the sign of s by the third coordinate of h x*. That is det h's sign when both
/// cameras lie on one side of the plane, as they do of a real one; a virtual plane
/// through three points may pass between them, and then only the points tell. With
/// their matches `initial` (K⁻¹x0) and the epipole `e` (K⁻¹e0), every point tells, on the
/// plane or off it: λ x0 = s h x* + β e with λ = Z0/Z* > 0, so s is the sign of the λ
/// that least squares gives for s = 1 (cheirality).
fn scale_sign(h: &Mat3, rays: &[Vec3], initial: &[Vec3], e: Option<Vec3>) -> f64 {
    let depth = |j: usize| {
        let hx = h * rays[j];
        match (initial.get(j), e) {
            (Some(a), Some(b)) if initial.len() == rays.len() => {
                // λ of min ‖λ a − μ b − h x*‖, its sign: the 2 × 2 normal equations.
                let (aa, ab, bb) = (a.dot(a), a.dot(&b), b.dot(&b));
                let lambda = bb * a.dot(&hx) - ab * b.dot(&hx);
                if aa * bb - ab * ab > 1e-12 * aa * bb {
                    lambda
                } else {
                    a.dot(&hx)
                }
            }
            (Some(a), None) if initial.len() == rays.len() => a.dot(&hx),
            _ => hx.z,
        }
    };
    let positive = (0..rays.len()).filter(|&j| depth(j) > 0.0).count();
    let negative = (0..rays.len()).filter(|&j| depth(j) < 0.0).count();
    match positive.cmp(&negative) {
        std::cmp::Ordering::Greater => 1.0,
        std::cmp::Ordering::Less => -1.0,
        std::cmp::Ordering::Equal => h.determinant().signum(),
    }
}

/// α0 for a pure translation (Proposition 2, eq. (19) 2α³ − T0α² + D0 = 0): of the
/// roots, the one for which G0 − αI is closest to rank one (docs/MATH.md item 3). Returns
/// (α0, σ₂(G0 − α0 I)/σ₁(G0)).
///
/// The root is then refined by a linear identity: for G0 = α(I + e mᵀ) every off-diagonal
/// entry satisfies α g_ij = T0 g_ij − (G0²)_ij, which stays well conditioned where the
/// cubic has a double root (b0 parallel to the plane, G0/α0 − I nilpotent).
pub fn translation_scale(g0: &Mat3) -> (f64, f64) {
    let g = balanced(g0);
    let norm = g.norm();
    let residual = |a: f64| {
        let s = (g - Mat3::identity() * a).singular_values();
        let mut v = [s[0], s[1], s[2]];
        v.sort_by(|x, y| y.total_cmp(x));
        v[1] / norm
    };
    // α > 0: det G(0) = 1 + n*ᵀb0/d* > 0 for a camera in front of the plane (the root
    // −1/2 of a near-identity G0 is never the translation's).
    let Some(best) = eq19_roots(&g)
        .into_iter()
        .filter(|a| a.is_finite() && *a > 0.0)
        .map(|a| (a, residual(a)))
        .min_by(|x, y| x.1.total_cmp(&y.1))
    else {
        return (f64::NAN, f64::INFINITY);
    };
    let (t0, g2) = (g.trace(), g * g);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                num += g[(i, j)] * (t0 * g[(i, j)] - g2[(i, j)]);
                den += g[(i, j)] * g[(i, j)];
            }
        }
    }
    let refined = num / den;
    if den > (1e-6 * norm).powi(2) && refined.is_finite() && refined > 0.0 {
        let r = residual(refined);
        if r <= best.1 {
            return (refined, r);
        }
    }
    best
}

/// The default relative tolerance of `motion = auto`.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;

/// Validate the tolerance of `auto`.
pub fn check_tolerance(tol: f64) -> Result<f64> {
    if tol.is_finite() && tol > 0.0 && tol < 1.0 {
        Ok(tol)
    } else {
        Err(GeometryError::invalid(
            "tolerance",
            "must be a number in (0, 1)",
        ))
    }
}

impl CollineationPath {
    /// Scale and split G0 (docs/MATH.md "One formula for all three cases") and prepare the
    /// path. `k` is needed for `general` and for camera poses; `tol` is the relative
    /// tolerance of `auto`.
    pub fn plan(
        g0: &InitialCollineation,
        request: MotionRequest,
        k: Option<&Intrinsics>,
        hints: &SelectionHints<'_>,
        tol: f64,
    ) -> Result<Self> {
        let tol = check_tolerance(tol)?;
        let motion = match request {
            MotionRequest::Rotation => Motion::Rotation,
            MotionRequest::Translation => Motion::Translation,
            MotionRequest::General => Motion::General,
            MotionRequest::Auto => match (classify(g0, tol), k) {
                (Some(m), _) => m,
                (None, Some(_)) => Motion::General,
                (None, None) => {
                    return Err(GeometryError::Undecidable(format!(
                        "G0 is neither a pure rotation nor a pure translation within tolerance {tol:e}; \
                         a general motion needs the intrinsics `k` (or set `motion`, or a larger `tolerance`)"
                    )))
                }
            },
        };
        let mut path = match motion {
            Motion::None => Self::identity_like(g0),
            Motion::Rotation => Self::rotation(g0, k)?,
            Motion::Translation => Self::translation(g0, k, hints)?,
            Motion::General => {
                let k = k.ok_or_else(|| {
                    GeometryError::NeedsIntrinsics(
                        "`motion: general` needs the intrinsics `k` to decompose the homography"
                            .into(),
                    )
                })?;
                Self::general(g0, k, hints)?
            }
        };
        path.scale = g0.in_given_scale(path.scale);
        Ok(path)
    }

    fn assemble(
        motion: Motion,
        scale: f64,
        g_initial: Mat3,
        rotation: SimilarRotation,
        model_phi0: Mat3,
    ) -> Self {
        let m = rotation.power(1.0);
        let phi0 = g_initial - m;
        let fit_residual = (phi0 - model_phi0).norm() / g_initial.norm();
        let mut warnings = Vec::new();
        if rotation.half_turn {
            warnings.push(Warning::HalfTurn);
        }
        Self {
            motion,
            scale,
            g_initial,
            log_m: rotation.log(),
            rotation,
            phi0,
            epipole: None,
            decomposition: None,
            pose: None,
            fit_residual,
            warnings,
        }
    }

    fn identity_like(g0: &InitialCollineation) -> Self {
        let scale = g0.matrix().determinant().cbrt();
        let mut p = Self::assemble(
            Motion::None,
            scale,
            g0.matrix() / scale,
            SimilarRotation::identity(),
            Mat3::zeros(),
        );
        p.pose = None;
        p
    }

    /// The rotation class by Proposition 1, which needs no K and so is exactly the same
    /// for every K̂; within [`CALIBRATED_NEAR_PI`] of π, where its division by sin φ loses
    /// the digits, R0 is read in the calibrated frame when K is given (the rotation
    /// nearest to K⁻¹G(0)K, its logarithm by a quaternion). "Two geodesics" is said when
    /// what G0 holds besides the rotation could reverse its direction
    /// ([`direction_undetermined`]; the misfit measured in the calibrated frame with K).
    fn rotation(g0: &InitialCollineation, k: Option<&Intrinsics>) -> Result<Self> {
        let scale = g0.matrix().determinant().cbrt();
        let g_initial = g0.matrix() / scale;
        let k_free = SimilarRotation::from_collineation(&g_initial);
        let (mut rotation, misfit) = match (k_free, k) {
            (Ok(r), Some(k)) if std::f64::consts::PI - r.angle >= CALIBRATED_NEAR_PI => {
                let h = k.inverse() * g_initial * k.matrix();
                let misfit =
                    nearest_rotation(&h).map_or(f64::INFINITY, |r0| (h - r0).norm() / 3f64.sqrt());
                (r, misfit)
            }
            (_, Some(k)) => {
                let h = k.inverse() * g_initial * k.matrix();
                let r0 = nearest_rotation(&h).ok_or_else(|| {
                    GeometryError::degenerate("g0", "K⁻¹ G0 K has no rotation part")
                })?;
                let r =
                    SimilarRotation::from_rotation_vector(&log_so3(&r0).0, k.matrix(), k.inverse());
                (r, (h - r0).norm() / 3f64.sqrt())
            }
            (Ok(r), None) => {
                let (m, g) = (balanced(&r.power(1.0)), balanced(&g_initial));
                let misfit = (g - m).norm() / g.norm();
                (r, misfit)
            }
            (Err(e), None) => return Err(e),
        };
        rotation.half_turn |= direction_undetermined(rotation.angle, misfit);
        let mut path = Self::assemble(Motion::Rotation, scale, g_initial, rotation, Mat3::zeros());
        if let Some(k) = k {
            let m = path.rotation.power(1.0);
            let rotation = nearest_rotation(&(k.inverse() * m * k.matrix())).map(|r| log_so3(&r).0);
            path.pose = rotation.map(|rotation| InitialPose {
                rotation,
                translation: Vec3::zeros(),
                normal: None,
            });
        }
        Ok(path)
    }

    fn translation(
        g0: &InitialCollineation,
        k: Option<&Intrinsics>,
        hints: &SelectionHints<'_>,
    ) -> Result<Self> {
        let cbrt = g0.matrix().determinant().cbrt();
        let (alpha, _) = translation_scale(&(g0.matrix() / cbrt));
        let scale = cbrt * alpha;
        if !scale.is_finite() || scale == 0.0 {
            return Err(GeometryError::degenerate(
                "g0",
                "no real root of eq. (19) fits a pure translation",
            ));
        }
        let g_initial = g0.matrix() / scale;
        let det = g_initial.determinant();
        if det.is_nan() || det <= 1e-9 {
            return Err(GeometryError::degenerate(
                "g0",
                format!(
                    "as a pure translation, det G(0) = 1 + n*ᵀb0/d* = {det:.3e} ≤ 0: \
                     the camera would cross the plane; no physical path exists"
                ),
            ));
        }
        let phi0 = g_initial - Mat3::identity();
        // Rank-one factor Φ0 ≈ σ u vᵀ.
        let svd = phi0.svd(true, true);
        let (u, v_t) = match (svd.u, svd.v_t) {
            (Some(u), Some(v)) => (u, v),
            _ => {
                return Err(GeometryError::degenerate(
                    "g0",
                    "the SVD of G0/α0 − I failed",
                ))
            }
        };
        let (i, sigma) = svd.singular_values.argmax();
        let model = u.column(i) * v_t.row(i) * sigma;
        let mut path = Self::assemble(
            Motion::Translation,
            scale,
            g_initial,
            SimilarRotation::identity(),
            model,
        );
        match k {
            Some(k) => {
                // K⁻¹ Φ0 K = (b0/d*) n*ᵀ: n* is the unit row direction, signed to face the points.
                let bn = k.inverse() * model * k.matrix();
                let svd = bn.svd(true, true);
                if let (Some(u), Some(v_t)) = (svd.u, svd.v_t) {
                    let (j, s) = svd.singular_values.argmax();
                    let mut n: Vec3 = v_t.row(j).transpose();
                    let mut b: Vec3 = u.column(j) * s;
                    let facing = facing_score(&n, k, hints.desired_points);
                    if facing < 0.0 {
                        n = -n;
                        b = -b;
                    }
                    path.epipole = Some(k.matrix() * b);
                    path.pose = Some(InitialPose {
                        rotation: Vec3::zeros(),
                        translation: b,
                        normal: Some(n),
                    });
                }
            }
            None => {
                let mut e: Vec3 = u.column(i) * sigma;
                if e.z < 0.0 {
                    e = -e;
                }
                path.epipole = Some(e);
            }
        }
        Ok(path)
    }

    fn general(
        g0: &InitialCollineation,
        k: &Intrinsics,
        hints: &SelectionHints<'_>,
    ) -> Result<Self> {
        let h = k.inverse() * g0.matrix() * k.matrix();
        let mut s = h.singular_values();
        s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
        let normalized =
            |xs: &[Vec3]| -> PointArray<Vec3> { xs.iter().map(|x| k.inverse() * x).collect() };
        let rays = normalized(hints.desired_points);
        let e = hints.epipole.map(|e| k.inverse() * e);
        let sign = if hints.matched.0.is_empty() {
            scale_sign(&h, &rays, &[], e)
        } else {
            let (desired, initial) = (normalized(hints.matched.0), normalized(hints.matched.1));
            scale_sign(&h, &desired, &initial, e)
        };
        let scale = sign * s[1];
        let hn = h / scale;
        let evidence = Evidence {
            rays: &rays,
            normal_hint: hints.normal,
            epipole_direction: e,
            essential: hints
                .fundamental
                .map(|f| k.matrix().transpose() * f * k.matrix()),
        };
        let decomposition = decompose(&hn, &evidence)?;
        let c = decomposition.chosen().clone();
        let mut rotation =
            SimilarRotation::from_rotation_vector(&c.rotation_vector, k.matrix(), k.inverse());
        let euclidean = exp_so3(&c.rotation_vector) + c.translation * c.normal.transpose();
        rotation.half_turn |=
            direction_undetermined(rotation.angle, (hn - euclidean).norm() / 3f64.sqrt());
        let model = k.matrix() * c.translation * (c.normal.transpose() * k.inverse());
        let mut path = Self::assemble(Motion::General, scale, g0.matrix() / scale, rotation, model);
        path.epipole = Some(k.matrix() * c.translation);
        path.pose = Some(InitialPose {
            rotation: c.rotation_vector,
            translation: c.translation,
            normal: Some(c.normal),
        });
        if decomposition.ambiguous {
            path.warnings.push(Warning::AmbiguousDecomposition {
                candidates: decomposition.candidates.len(),
            });
        }
        if decomposition.behind > 0 {
            path.warnings.push(Warning::PointsBehindPlane {
                points: decomposition.behind,
            });
        }
        path.decomposition = Some(decomposition);
        Ok(path)
    }

    /// G(t) and Ġ(t) by the unified formula.
    #[inline]
    pub fn sample(&self, t: f64) -> PathSample {
        let q = timing_q(t);
        let q_dot = timing_q_dot(t);
        let p = self.rotation.power(1.0 - q);
        // At rest (t = 0, 1) Ġ is exactly zero, not −0.
        let g_dot = if q_dot == 0.0 {
            Mat3::zeros()
        } else {
            (self.log_m * p + self.phi0) * (-q_dot)
        };
        PathSample {
            t,
            q,
            g: p + self.phi0 * (1.0 - q),
            g_dot,
        }
    }

    /// The planned camera pose at t (needs K at planning time).
    pub fn camera_pose(&self, t: f64) -> Option<CameraPose> {
        let pose = self.pose.as_ref()?;
        let s = 1.0 - timing_q(t);
        let rotation = pose.rotation * s;
        let translation = pose.translation * s;
        let centre = -(exp_so3(&rotation).transpose() * translation);
        Some(CameraPose {
            rotation,
            translation,
            centre,
        })
    }

    /// The camera's angular speed ‖ω‖ = ‖r0‖ q̇ and translational speed ‖ḃ/d*‖ = ‖b0/d*‖ q̇ at t,
    /// per unit t (needs K at planning time).
    pub fn camera_speeds(&self, t: f64) -> Option<(f64, f64)> {
        let pose = self.pose.as_ref()?;
        let q_dot = timing_q_dot(t);
        Some((
            pose.rotation.norm() * q_dot,
            pose.translation.norm() * q_dot,
        ))
    }

    pub fn motion(&self) -> Motion {
        self.motion
    }

    /// λ with G0 = λ G(0).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// G(0) = G0/λ.
    pub fn initial(&self) -> &Mat3 {
        &self.g_initial
    }

    /// M = K R0 K⁻¹.
    pub fn rotation_part(&self) -> Mat3 {
        self.rotation.power(1.0)
    }

    /// Φ0 = G(0) − M (rank one, plus the fit residual).
    pub fn rank_one_part(&self) -> &Mat3 {
        &self.phi0
    }

    /// φ, the rotation angle of R0.
    pub fn rotation_angle(&self) -> f64 {
        self.rotation.angle
    }

    /// The epipole e0 = K b0/d* in the scale of G(0) (direction only without K), or
    /// `None` for a rotation.
    pub fn epipole(&self) -> Option<Vec3> {
        self.epipole
    }

    pub fn decomposition(&self) -> Option<&Decomposition> {
        self.decomposition.as_ref()
    }

    pub fn initial_pose(&self) -> Option<&InitialPose> {
        self.pose.as_ref()
    }

    /// ‖G(0) − M − e0 m*ᵀ‖/‖G(0)‖: how far G0 is from its class (0 for exact input).
    pub fn fit_residual(&self) -> f64 {
        self.fit_residual
    }

    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// Replace the epipole by one estimated elsewhere (same scale as G(0)); used by the
    /// feature pipeline when e0 comes from image data.
    pub fn with_epipole(mut self, e0: Option<Vec3>) -> Self {
        self.epipole = e0;
        self
    }
}

/// Σ n·(K⁻¹x*) over the reference points (or n_z without points): > 0 when the plane faces them.
fn facing_score(n: &Vec3, k: &Intrinsics, points: &[Vec3]) -> f64 {
    if points.is_empty() {
        n.z
    } else {
        points.iter().map(|x| n.dot(&(k.inverse() * x))).sum()
    }
}

//! Feature trajectories in the image (Section 6 of the paper, docs/MATH.md "Features"):
//!
//! hᵢ(t) = G(t) x*ᵢ + βᵢ e(t),  e(t) = (1 − q) e0,  sᵢ*(t) = (hᵢ₁/hᵢ₃, hᵢ₂/hᵢ₃)  (eqs. (24)–(27))
//!
//! with G0, the plane and e0 taken from the request or estimated from matched points,
//! and βᵢ by least squares over all components of (G(0)x*ᵢ + βᵢe0) × x0ᵢ = 0 (docs/MATH.md
//! item 5, in place of eq. (26)).

use std::borrow::Cow;

use super::collineation::{CameraPose, InitialPose};
use super::collineation::{
    CollineationPath, InitialCollineation, Intrinsics, MotionRequest, SelectionHints,
};
use super::coplanarity::{self, PlaneEvidence};
use super::deadline::Deadline;
use super::error::{GeometryError, Result};
use super::estimation::{
    self, dehomogenize, estimate_homography, fundamental_8point, plane_homography,
    sampson_distance, transfer_error, Point,
};
use super::in_view::{self, CameraPath, Imaging, InView};
use super::speed::Speeds;
use super::warning::{Undetermined, Warning};
use super::{timing_q, timing_q_dot, Mat3, Motion, PointArray, Times, Vec3};

/// Pixel tolerance under which a homography "fits every point" (coplanar target) when the
/// data are too few for the test (fewer than [`coplanarity::MIN_POINTS`]).
pub const DEFAULT_COPLANAR_TOLERANCE_PX: f64 = 1.0;

/// The largest entry of a given epipole must lie in this range (any scale is the same
/// point; beyond it the squares that give β leave the range of a double).
pub const EPIPOLE_SCALE_RANGE: std::ops::RangeInclusive<f64> = 1e-100..=1e100;

/// Where a quantity came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Given,
    Estimated,
    Decomposition,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Given => "given",
            Self::Estimated => "estimated",
            Self::Decomposition => "decomposition",
        }
    }
}

/// The reference plane Π.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// G0 was given: its plane.
    Given,
    /// One homography fits every (inlier) point.
    Coplanar,
    /// A virtual plane through three of the points.
    Virtual([usize; 3]),
}

impl Plane {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Given => "given",
            Self::Coplanar => "coplanar",
            Self::Virtual(_) => "virtual",
        }
    }
}

/// What the pipeline needs besides the points.
#[derive(Debug, Clone)]
pub struct FeatureInput<'a> {
    /// x0ᵢ, initial image.
    pub initial: &'a [Point],
    /// x*ᵢ, desired image.
    pub desired: &'a [Point],
    pub g0: Option<Mat3>,
    pub epipole: Option<Vec3>,
    pub k: Option<&'a Intrinsics>,
    pub motion: MotionRequest,
    pub normal_hint: Option<Vec3>,
    pub tolerance: f64,
    pub plane_points: Option<[usize; 3]>,
    /// Robust estimation (outliers flagged), and its inlier threshold; `None`: every
    /// match is an inlier.
    pub robust: Option<InlierThreshold>,
    /// A pixel tolerance under which one homography "fits every point": the caller's
    /// override of the test of the data ([`coplanarity`]), `None` to let the data decide.
    pub coplanar_tolerance_px: Option<f64>,
    /// The image noise of the matches, σ px in each coordinate (the tracker's), when the
    /// caller knows it: plane-or-not is then the χ² test at σ at every n ≥ 5, and robust
    /// estimation's thresholds come from it ([`coplanarity`]).
    pub noise_px: Option<f64>,
    /// The inliers decided already, and what robust estimation used for them: the
    /// replans of [`uncertainty`](super::uncertainty) hold the first plan's, so that the
    /// noise model and MSAC run once per request, not once per replan.
    pub held_inliers: Option<(&'a [bool], Option<RobustReport>)>,
    /// When the robust loops and the stages give up ([`GeometryError::DeadlinePassed`]).
    pub deadline: Deadline,
}

/// The inlier threshold of robust estimation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InlierThreshold {
    /// The caller's, on the transfer error in the initial image (px).
    Pixels(f64),
    /// From the noise the matches show (docs/MATH.md, "Outliers"): σ̂ by least quantile
    /// of squares, the thresholds the 99.9 % radii of the Sampson errors at σ̂.
    FromNoise,
}

/// What robust estimation used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustReport {
    /// The threshold of the model whose mask was taken (px): the caller's, or the 99.9 %
    /// radius at σ̂ of its Sampson error (3.72 σ̂ for H, 3.29 σ̂ for F).
    pub threshold_px: f64,
    /// σ̂ by least quantile of squares, when the threshold came from it.
    pub noise_px: Option<f64>,
    /// Matches that repeat an earlier one exactly (both positions), merged into it for
    /// the estimation; each is reported as its original is.
    pub merged: usize,
}

/// The planned features, ready to be sampled.
#[derive(Debug, Clone)]
pub struct FeaturePlan {
    pub path: CollineationPath,
    pub g0_source: Source,
    pub plane: Plane,
    /// e0 as used by the trajectories (any scale; βᵢ carries the rest), none for rotation.
    pub epipole: Option<Vec3>,
    pub epipole_source: Option<Source>,
    pub beta: Vec<f64>,
    pub residual_px: Vec<f64>,
    pub inliers: Vec<bool>,
    /// What the data said about the plane, when they decided it.
    pub plane_evidence: Option<PlaneEvidence>,
    /// What robust estimation used, when it was asked for.
    pub robust: Option<RobustReport>,
    /// The pipeline's warnings (the path's are [`CollineationPath::warnings`]).
    pub warnings: Vec<Warning>,
    desired_h: PointArray<Vec3>,
    /// The matches the estimation used: the inliers less the merged duplicates.
    estimated: Vec<bool>,
    /// The path that keeps the target in view, when it had to differ from the optimal one
    /// ([`FeaturePlan::keep_in_view`]): the samples are then those of this path.
    constrained: Option<Box<(Imaging, CameraPath)>>,
}

/// Whether the points stay in the image.
#[derive(Debug, Clone, PartialEq)]
pub struct Visibility {
    pub inside: bool,
    pub min_margin_px: f64,
    /// (point, first sample time at which it is outside).
    pub exits: Vec<(usize, f64)>,
}

/// The sampled trajectories: `points` and `velocities` are row-major, sample by sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    pub times: Vec<f64>,
    pub point_count: usize,
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    /// Zᵢ(t)/Z*ᵢ, per sample and point.
    pub depth_ratios: Vec<f64>,
    pub visibility: Option<Visibility>,
}

impl Trajectories {
    /// The points of sample `k`.
    pub fn sample_points(&self, k: usize) -> &[[f64; 2]] {
        &self.points[k * self.point_count..(k + 1) * self.point_count]
    }

    pub fn sample_velocities(&self, k: usize) -> &[[f64; 2]] {
        &self.velocities[k * self.point_count..(k + 1) * self.point_count]
    }

    pub fn sample_depth_ratios(&self, k: usize) -> &[f64] {
        &self.depth_ratios[k * self.point_count..(k + 1) * self.point_count]
    }
}

/// The points are usable: as many of each, at least 4, finite, and (unless robust
/// estimation sorts them out, `duplicates_allowed`) no position twice in an image.
fn check_points(initial: &[Point], desired: &[Point], duplicates_allowed: bool) -> Result<()> {
    if initial.len() != desired.len() {
        return Err(GeometryError::invalid(
            "points",
            "every point needs an initial and a desired position",
        ));
    }
    if initial.len() < 4 {
        return Err(GeometryError::invalid(
            "points",
            format!(
                "at least 4 matched points are needed, got {}",
                initial.len()
            ),
        ));
    }
    for (i, (a, b)) in initial.iter().zip(desired).enumerate() {
        if !(a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite()) {
            return Err(GeometryError::invalid(
                format!("points[{i}]"),
                "coordinates must be finite numbers",
            ));
        }
    }
    if duplicates_allowed {
        return Ok(());
    }
    let mut order: PointArray<usize> = (0..desired.len()).collect();
    for (set, name) in [(desired, "desired"), (initial, "initial")] {
        order.sort_by(|&a, &b| {
            set[a]
                .x
                .total_cmp(&set[b].x)
                .then(set[a].y.total_cmp(&set[b].y))
        });
        for w in order.windows(2) {
            if same_position(&set[w[0]], &set[w[1]]) {
                let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
                return Err(GeometryError::degenerate(
                    "points",
                    format!("points[{a}] and points[{b}] have the same {name} position: remove the duplicate"),
                ));
            }
        }
    }
    Ok(())
}

/// Two positions that are one, to rounding.
fn same_position(a: &Point, b: &Point) -> bool {
    (a - b).norm() <= 1e-9 * (1.0 + a.norm())
}

/// For each match, the earlier match it repeats exactly (both positions), if any: a
/// detector such as SIFT gives one keypoint per dominant orientation at one position,
/// and both find the same partner.
fn duplicates(initial: &[Point], desired: &[Point]) -> Vec<Option<usize>> {
    let n = desired.len();
    let mut order: Vec<usize> = (0..n).collect();
    let key = |j: usize| [desired[j].x, desired[j].y, initial[j].x, initial[j].y];
    order.sort_by(|&a, &b| {
        let (ka, kb) = (key(a), key(b));
        ka.iter()
            .zip(&kb)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(a.cmp(&b))
    });
    let mut copy_of = vec![None; n];
    for w in order.windows(2) {
        let (a, b) = (w[0], w[1]);
        if same_position(&desired[a], &desired[b]) && same_position(&initial[a], &initial[b]) {
            copy_of[b] = Some(copy_of[a].unwrap_or(a));
        }
    }
    copy_of
}

/// Indices of the three points spanning the largest triangle (exact up to 64 points,
/// by coordinate ascent beyond).
pub fn largest_triangle(points: &[Point], candidates: &[usize]) -> Option<[usize; 3]> {
    let area = |a: usize, b: usize, c: usize| {
        let (u, v) = (points[b] - points[a], points[c] - points[a]);
        (u.x * v.y - u.y * v.x).abs()
    };
    let n = candidates.len();
    if n < 3 {
        return None;
    }
    let mut best = (0.0, [candidates[0], candidates[1], candidates[2]]);
    if n <= 64 {
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let a = area(candidates[i], candidates[j], candidates[k]);
                    if a > best.0 {
                        best = (a, [candidates[i], candidates[j], candidates[k]]);
                    }
                }
            }
        }
    } else {
        let c = candidates
            .iter()
            .fold(Point::zeros(), |s, &i| s + points[i])
            / n as f64;
        let far = |from: Point, skip: &[usize]| {
            candidates
                .iter()
                .copied()
                .filter(|i| !skip.contains(i))
                .max_by(|&a, &b| {
                    (points[a] - from)
                        .norm()
                        .total_cmp(&(points[b] - from).norm())
                })
        };
        let a = far(c, &[])?;
        let b = far(points[a], &[a])?;
        let mut tri = [
            a,
            b,
            candidates.iter().copied().find(|&i| i != a && i != b)?,
        ];
        for _ in 0..4 {
            for slot in 0..3 {
                let (p, q) = (tri[(slot + 1) % 3], tri[(slot + 2) % 3]);
                if let Some(&best_i) = candidates
                    .iter()
                    .filter(|&&i| i != p && i != q)
                    .max_by(|&&x, &&y| area(p, q, x).total_cmp(&area(p, q, y)))
                {
                    tri[slot] = best_i;
                }
            }
        }
        best = (area(tri[0], tri[1], tri[2]), tri);
    }
    (best.0 > 0.0).then_some(best.1)
}

/// The points `mask` keeps: `points` itself when it keeps all (the usual case, without
/// `robust`), else a copy of those kept.
fn kept<'a>(points: &'a [Point], mask: &[bool]) -> Cow<'a, [Point]> {
    let count = mask.iter().filter(|&&m| m).count();
    if count == points.len() {
        return Cow::Borrowed(points);
    }
    let mut out = Vec::with_capacity(count);
    out.extend(points.iter().zip(mask).filter(|(_, &m)| m).map(|(p, _)| *p));
    Cow::Owned(out)
}

/// The matches of the sample `s`, desired and initial.
fn subset(desired: &[Point], initial: &[Point], s: &[usize]) -> (Vec<Point>, Vec<Point>) {
    s.iter().map(|&j| (desired[j], initial[j])).unzip()
}

/// H-MSAC iterations when F-MSAC can take over.
const H_ITERATIONS_WITH_F_FALLBACK: usize = 500;

/// Matches the noise estimate of robust estimation needs (LMedS on H: 4-point samples,
/// and a median that 50 % of outliers cannot move).
pub const MIN_POINTS_FOR_NOISE: usize = 8;
/// χ² quantiles of χ²(2) and χ²(1): at [`LQS_QUANTILE`], the median, and 99.9 %.
const CHI2_2: (f64, f64, f64) = (0.713_350, 1.386_294, 13.815_511);
const CHI2_1: (f64, f64, f64) = (0.148_472, 0.454_936, 10.827_566);
/// The most F's σ falls below the noise on a plane's matches, as a factor (6.6 seen).
const OVERFIT_RATIO: f64 = 8.0;
/// The quantile least-quantile-of-squares minimizes over the matches outside a sample:
/// below the median, since an 8-point sample of 16 matches with 4 mismatches leaves
/// half of the other 8 wrong.
const LQS_QUANTILE: f64 = 0.3;
/// The smallest σ̂ a threshold is derived from: exact matches give a σ̂ of rounding.
const MIN_NOISE_PX: f64 = 0.005;
/// Confidence that least quantile of squares drew one all-inlier sample.
const LQS_CONFIDENCE: f64 = 0.99;

/// σ of one model by least quantile of squares (its squared errors `error`, minimal
/// samples of `sample_size` fitted by `fit`): the matches within the 99.9 % radius of the
/// best quantile's scale, the model refitted to them (`refit`), and σ = √(Σ r² / dof)
/// over the refitted model's matches within the 99.9 % radius of its median,
/// dof = `per_match` · m − `params`.
#[allow(clippy::too_many_arguments)]
fn lqs_sigma<M>(
    desired: &[Point],
    initial: &[Point],
    sample_size: usize,
    (quantile_chi2, median_chi2, inlier_chi2): (f64, f64, f64),
    (per_match, params): (f64, f64),
    fit: impl Fn(&[Point], &[Point]) -> Option<M>,
    refit: impl Fn(&[Point], &[Point]) -> Option<M>,
    error: impl Fn(&M, usize) -> f64,
    deadline: Deadline,
) -> Option<f64> {
    let n = desired.len();
    let (m0, first) = estimation::lqs(
        n,
        sample_size,
        estimation::lqs_iterations(sample_size, LQS_CONFIDENCE),
        LQS_QUANTILE,
        |s| {
            let (d, i) = subset(desired, initial, s);
            fit(&d, &i)
        },
        |m, j| error(m, j).sqrt(),
        deadline,
    )?;
    // The refits below cost O(n) each: none once the deadline has passed.
    if deadline.passed() {
        return None;
    }
    let bound = m0 / quantile_chi2 * inlier_chi2;
    let mask: Vec<bool> = (0..n).map(|j| error(&first, j) <= bound).collect();
    let model = refit(&kept(desired, &mask), &kept(initial, &mask)).unwrap_or(first);
    let r2: Vec<f64> = (0..n).map(|j| error(&model, j)).collect();
    let mut sorted = r2.clone();
    let median = *sorted.select_nth_unstable_by(n / 2, f64::total_cmp).1;
    let bound = median / median_chi2 * inlier_chi2;
    let (sum, count) = r2
        .iter()
        .filter(|&&v| v <= bound)
        .fold((0.0f64, 0.0f64), |(s, c), v| (s + v, c + 1.0));
    let sigma = (sum / (per_match * count - params).max(1.0)).sqrt();
    sigma.is_finite().then_some(sigma)
}

/// The noise the matches show, robustly (docs/MATH.md, "Outliers"): σ_h of the
/// homography's Sampson errors, and with more than 8 matches σ_f of F's ([`lqs_sigma`]).
/// The noise lies between: parallax raises σ_h, and F fits a plane's matches too well,
/// which lowers σ_f (to 1/6.6 of σ_h on planes in the tests). So σ̂ is σ_h, but at most
/// [`OVERFIT_RATIO`] σ_f: off a plane, where σ_h is the parallax's, the thresholds are
/// then a few times the noise's instead of the parallax's.
fn robust_noise(desired: &[Point], initial: &[Point], deadline: Deadline) -> Option<f64> {
    #[cfg(test)]
    tests::NOISE_FITS.with(|c| c.set(c.get() + 1));
    let n = desired.len();
    let h_error =
        |g: &Mat3, j: usize| estimation::homography_sampson_squared(g, &desired[j], &initial[j]);
    let sigma_h = lqs_sigma(
        desired,
        initial,
        4,
        CHI2_2,
        (2.0, 8.0),
        |d, i| estimation::homography_dlt(d, i).ok(),
        |d, i| estimate_homography(d, i).ok(),
        h_error,
        deadline,
    )?;
    let sigma_f = (n > 8 && !deadline.passed())
        .then(|| {
            lqs_sigma(
                desired,
                initial,
                8,
                CHI2_1,
                (1.0, 7.0),
                |d, i| fundamental_8point(d, i).ok(),
                |d, i| estimation::estimate_fundamental(d, i).ok(),
                |f, j| sampson_distance(f, &desired[j], &initial[j]).powi(2),
                deadline,
            )
        })
        .flatten();
    let sigma = sigma_f.map_or(sigma_h, |f| sigma_h.min(OVERFIT_RATIO * f));
    Some(sigma.max(MIN_NOISE_PX))
}

/// Robust inlier mask: MSAC on the homography; when it explains fewer than half of the
/// points and there are ≥ 8, MSAC on the fundamental matrix (Sampson distance). With the
/// caller's threshold the homography's residual is the transfer error; with one from
/// σ̂, both models' Sampson errors, against their 99.9 % radii.
fn robust_inliers(
    desired: &[Point],
    initial: &[Point],
    threshold: InlierThreshold,
    noise_px: Option<f64>,
    deadline: Deadline,
) -> Result<(Vec<bool>, RobustReport)> {
    let n = desired.len();
    // The caller's threshold, or the 99.9 % radii of both models' Sampson errors at σ̂.
    let (tau_h, tau_f, noise) = match (threshold, noise_px) {
        (InlierThreshold::Pixels(t), _) => (t, t, None),
        // The caller's noise (checked > 0 with the input) needs no estimate, at any n.
        (InlierThreshold::FromNoise, Some(sigma)) => (
            CHI2_2.2.sqrt() * sigma,
            CHI2_1.2.sqrt() * sigma,
            Some(sigma),
        ),
        (InlierThreshold::FromNoise, None) => {
            if n < MIN_POINTS_FOR_NOISE {
                return Err(GeometryError::invalid(
                    "robust.threshold_px",
                    format!(
                        "without a threshold the noise is estimated from the matches, which \
                         needs at least {MIN_POINTS_FOR_NOISE} of them ({n} given): give \
                         `threshold_px`, or the noise as `noise_px`"
                    ),
                ));
            }
            let sigma = robust_noise(desired, initial, deadline);
            deadline.check()?;
            let sigma = sigma.ok_or_else(|| {
                GeometryError::degenerate("points", "robust estimation found no homography")
            })?;
            (
                CHI2_2.2.sqrt() * sigma,
                CHI2_1.2.sqrt() * sigma,
                Some(sigma),
            )
        }
    };
    let noise_px = noise;
    let mut report = RobustReport {
        threshold_px: tau_h,
        noise_px,
        merged: 0,
    };
    let fit_h = |s: &[usize]| {
        let (d, p) = subset(desired, initial, s);
        estimation::homography_dlt(&d, &p).ok()
    };
    // With ≥ 8 points F-MSAC follows when the plane explains less than half of them, so
    // H-MSAC needs only enough iterations for ≥ 40 % inliers (267 at 99.9 % confidence).
    let h_iterations = if n >= 8 {
        H_ITERATIONS_WITH_F_FALLBACK
    } else {
        estimation::RANSAC_MAX_ITERATIONS
    };
    let h_residual = |g: &Mat3, j: usize| {
        if noise_px.is_some() {
            estimation::homography_sampson_squared(g, &desired[j], &initial[j]).sqrt()
        } else {
            transfer_error(g, &desired[j], &initial[j])
        }
    };
    let h_mask = estimation::msac(n, 4, h_iterations, tau_h, fit_h, h_residual, deadline);
    deadline.check()?;
    let h_mask = h_mask.ok_or_else(|| {
        GeometryError::degenerate("points", "robust estimation found no homography")
    })?;
    let h_mask = refit_mask(
        h_mask,
        desired,
        initial,
        |d, i| estimate_homography(d, i).ok(),
        h_residual,
        tau_h,
    );
    let h_count = h_mask.iter().filter(|m| **m).count();
    if h_count * 2 >= n || n < 8 {
        return Ok((h_mask, report));
    }
    let f_mask = f_inliers(desired, initial, tau_f, deadline);
    deadline.check()?;
    let mask = f_mask
        .filter(|m| m.iter().filter(|x| **x).count() > h_count)
        .map_or(h_mask, |m| {
            report.threshold_px = tau_f;
            m
        });
    Ok((mask, report))
}

/// F-MSAC's mask at threshold `tau` on the Sampson distance, refitted ([`refit_mask`]).
fn f_inliers(
    desired: &[Point],
    initial: &[Point],
    tau: f64,
    deadline: Deadline,
) -> Option<Vec<bool>> {
    let n = desired.len();
    let fit_f = |s: &[usize]| {
        let (d, p) = subset(desired, initial, s);
        fundamental_8point(&d, &p).ok()
    };
    let f_residual = |f: &Mat3, j: usize| sampson_distance(f, &desired[j], &initial[j]);
    let mask = estimation::msac(
        n,
        8,
        estimation::RANSAC_MAX_ITERATIONS,
        tau,
        fit_f,
        f_residual,
        deadline,
    )?;
    Some(refit_mask(
        mask,
        desired,
        initial,
        |d, i| estimation::estimate_fundamental(d, i).ok(),
        f_residual,
        tau,
    ))
}

/// MSAC's mask is that of its best minimal sample, whose model carries the noise of 4
/// or 8 matches: the model refitted to the mask's matches, and the mask of that model,
/// twice, kept while it does not shrink.
fn refit_mask<M>(
    mut mask: Vec<bool>,
    desired: &[Point],
    initial: &[Point],
    fit: impl Fn(&[Point], &[Point]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    threshold: f64,
) -> Vec<bool> {
    for _ in 0..2 {
        let (d, i) = (kept(desired, &mask), kept(initial, &mask));
        let Some(model) = fit(&d, &i) else { break };
        let next: Vec<bool> = (0..mask.len())
            .map(|j| residual(&model, j) <= threshold)
            .collect();
        let count = |m: &[bool]| m.iter().filter(|&&x| x).count();
        if count(&next) < count(&mask) {
            break;
        }
        mask = next;
    }
    mask
}

/// Plan the features, stage by stage: check the input, find the inliers, estimate G0
/// and the plane, plan the collineation path (decomposition), choose the epipole, fit βᵢ.
/// Sampling ([`FeaturePlan::trajectories`]) and the visibility check follow.
pub fn plan(input: &FeatureInput<'_>) -> Result<FeaturePlan> {
    check_input(input)?;
    let (estimated, inliers, robust) = inlier_mask(input)?;
    input.deadline.check()?;
    let reference = reference_plane(input, &estimated)?;
    input.deadline.check()?;
    let desired_h: PointArray<Vec3> = input
        .desired
        .iter()
        .map(|p| Vec3::new(p.x, p.y, 1.0))
        .collect();
    let path = plan_path(input, &reference, &estimated, &desired_h)?;
    let (epipole, epipole_source) = trajectory_epipole(&path, reference.epipole);
    let path = path.with_epipole(epipole);
    let coplanar = matches!(reference.plane, Plane::Coplanar);
    let (beta, residual_px) = fit_beta(
        path.initial(),
        epipole.filter(|_| !coplanar),
        &desired_h,
        input.initial,
    )?;
    Ok(FeaturePlan {
        path,
        g0_source: reference.g0_source,
        plane: reference.plane,
        epipole,
        epipole_source,
        beta,
        residual_px,
        inliers,
        plane_evidence: reference.evidence,
        robust,
        warnings: reference.warnings,
        desired_h,
        estimated,
        constrained: None,
    })
}

/// Stage 1: the points and options are usable.
fn check_input(input: &FeatureInput<'_>) -> Result<()> {
    check_points(input.initial, input.desired, input.robust.is_some())?;
    let n = input.initial.len();
    if input
        .coplanar_tolerance_px
        .is_some_and(|t| !(t.is_finite() && t > 0.0))
    {
        return Err(GeometryError::invalid(
            "coplanar_tolerance_px",
            "must be a number > 0",
        ));
    }
    if input.noise_px.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(GeometryError::invalid("noise_px", "must be a number > 0"));
    }
    if let Some(p) = input.plane_points {
        if let Some(&bad) = p.iter().find(|&&i| i >= n) {
            return Err(GeometryError::invalid(
                "plane_points",
                format!("index {bad} is out of range (there are {n} points)"),
            ));
        }
        if p[0] == p[1] || p[1] == p[2] || p[0] == p[2] {
            return Err(GeometryError::invalid(
                "plane_points",
                "the three indices must be distinct",
            ));
        }
    }
    if let Some(e) = input.epipole {
        let largest = e.amax();
        if !e.iter().all(|v| v.is_finite()) || largest == 0.0 {
            return Err(GeometryError::invalid(
                "epipole",
                "must be a finite, non-zero homogeneous point",
            ));
        }
        // β comes from |e × x0|², which underflows or overflows far from 1 (the
        // norm of 1e-200 · e is 0), and βᵢ is given in the epipole's own scale.
        if !EPIPOLE_SCALE_RANGE.contains(&largest) {
            return Err(GeometryError::invalid(
                "epipole",
                format!(
                    "its largest entry, {largest:e}, is too far from 1 to compute with: give the \
                     same point at another scale (divided by {largest:e}, say), β follows it"
                ),
            ));
        }
    }
    Ok(())
}

/// The estimation's mask, the inliers reported, and what robust estimation used.
type Masks = (Vec<bool>, Vec<bool>, Option<RobustReport>);

/// Stage 2: the matches the estimation uses (the inliers, all of them without `robust`,
/// less the exact duplicates of earlier ones, which robust estimation merges), the
/// inliers reported (a duplicate is what its original is), and what robust estimation
/// used.
fn inlier_mask(input: &FeatureInput<'_>) -> Result<Masks> {
    let n = input.initial.len();
    let (estimated, inliers, report) = match (input.held_inliers, input.robust) {
        (Some((mask, report)), _) if mask.len() == n => (mask.to_vec(), mask.to_vec(), report),
        (_, Some(InlierThreshold::Pixels(t))) if !(t.is_finite() && t > 0.0) => {
            return Err(GeometryError::invalid(
                "robust.threshold_px",
                "must be a number > 0",
            ))
        }
        (_, Some(threshold)) => {
            let copy_of = duplicates(input.initial, input.desired);
            let unique: Vec<usize> = (0..n).filter(|&j| copy_of[j].is_none()).collect();
            let (d, i) = subset(input.desired, input.initial, &unique);
            let (mask, mut report) =
                robust_inliers(&d, &i, threshold, input.noise_px, input.deadline)?;
            report.merged = n - unique.len();
            let mut estimated = vec![false; n];
            for (&j, &m) in unique.iter().zip(&mask) {
                estimated[j] = m;
            }
            let inliers = (0..n).map(|j| estimated[copy_of[j].unwrap_or(j)]).collect();
            (estimated, inliers, Some(report))
        }
        (_, None) => (vec![true; n], vec![true; n], None),
    };
    let count = estimated.iter().filter(|&&m| m).count();
    if count < 4 {
        return Err(GeometryError::degenerate(
            "points",
            format!("only {count} inliers: at least 4 are needed"),
        ));
    }
    Ok((estimated, inliers, report))
}

/// What stage 3 found: G0, the plane it belongs to, and an epipole from the data.
struct Reference {
    g0: InitialCollineation,
    g0_source: Source,
    plane: Plane,
    epipole: Option<(Vec3, Source)>,
    evidence: Option<PlaneEvidence>,
    warnings: Vec<Warning>,
}

/// Stage 3: G0 and its plane, given or estimated (the coplanar homography, or a virtual
/// plane through three points with the epipole of F: docs/MATH.md, "Features").
fn reference_plane(input: &FeatureInput<'_>, inliers: &[bool]) -> Result<Reference> {
    let (initial, desired) = (input.initial, input.desired);
    let (d_in, i_in) = (kept(desired, inliers), kept(initial, inliers));
    // Plane or not: the caller's tolerance when given, else the data's test (with ≥ 10
    // points), else the default tolerance.
    let mut evidence = None;
    let mut fits_all = |g: &Mat3| {
        let by_tolerance = |tol_px: f64| {
            d_in.iter()
                .zip(i_in.iter())
                .all(|(d, i)| transfer_error(g, d, i) <= tol_px)
        };
        match input.coplanar_tolerance_px {
            Some(tol_px) => by_tolerance(tol_px),
            None => {
                // The caller's noise at every n; else the data's (≥ 10 matches), else the
                // default noise (5–9); 4 matches always fit a homography.
                let tested = match input.noise_px {
                    Some(sigma) => {
                        coplanarity::plane_evidence_with_noise(g, &d_in, &i_in, sigma, true)
                    }
                    None => coplanarity::plane_evidence(g, &d_in, &i_in).or_else(|| {
                        coplanarity::plane_evidence_with_noise(
                            g,
                            &d_in,
                            &i_in,
                            coplanarity::DEFAULT_NOISE_PX,
                            false,
                        )
                    }),
                };
                match tested {
                    Some(e) => {
                        evidence = Some(e);
                        e.coplanar
                    }
                    None => by_tolerance(DEFAULT_COPLANAR_TOLERANCE_PX),
                }
            }
        }
    };
    let mut warnings = Vec::new();
    let mut data_epipole: Option<(Vec3, Source)> = input.epipole.map(|e| (e, Source::Given));
    // F refined on its Sampson errors (pixels, not algebra): the plane test's when it
    // fitted one to these matches, else fitted here.
    let estimate_epipole = |d: &[Point], i: &[Point], evidence: Option<PlaneEvidence>| {
        let fitted = match evidence.and_then(|e| e.fundamental) {
            Some(fit) => fit,
            None => estimation::fit_fundamental(d, i)?,
        };
        let mut f = estimation::determined(fitted)?;
        // With K the epipolar geometry is a calibrated camera's, 5 degrees of freedom.
        if let Some(k) = input.k {
            if let Some(e) = estimation::refine_essential(
                &f,
                k.matrix(),
                k.inverse(),
                d,
                i,
                estimation::F_ITERATIONS,
            ) {
                f = e;
            }
        }
        let e = estimation::epipole_of(&f)
            .ok_or_else(|| GeometryError::degenerate("points", "no epipole from F"))?;
        Ok::<_, GeometryError>((f, e))
    };
    let (g0, g0_source, plane) = match input.g0 {
        Some(g) => {
            if !fits_all(&g) && data_epipole.is_none() && d_in.len() >= 8 {
                // As without G0: points that do not determine F are said, not refused.
                match fundamental_undetermined(&g, &d_in, &i_in, evidence.as_ref()) {
                    Some((why, _)) => warnings.push(Warning::EpipoleUndetermined(why)),
                    None => {
                        let (_, e) = estimate_epipole(&d_in, &i_in, evidence)?;
                        data_epipole = Some((e, Source::Estimated));
                    }
                }
            }
            (g, Source::Given, Plane::Given)
        }
        None => {
            let h = estimate_homography(&d_in, &i_in)?;
            let coplanar = fits_all(&h);
            // Points that do not determine F (no parallax where a virtual plane is asked
            // for, at any n: a planar target, a pure rotation; too few matches, or too few
            // off the plane; an 8-point system with several null directions): the
            // homography of all of them is the plane.
            let undetermined = if coplanar {
                input
                    .plane_points
                    .is_some()
                    .then_some((Undetermined::NoParallax, h))
            } else if data_epipole.is_none() {
                fundamental_undetermined(&h, &d_in, &i_in, evidence.as_ref())
            } else {
                None
            };
            if let Some((why, plane)) = undetermined {
                warnings.push(Warning::EpipoleUndetermined(why));
                (plane, Source::Estimated, Plane::Coplanar)
            } else if coplanar && input.plane_points.is_none() {
                (h, Source::Estimated, Plane::Coplanar)
            } else {
                // F from the data, or the caller's epipole alone.
                let (e0, fundamental) = match data_epipole {
                    Some((e, _)) => (e, None),
                    None => {
                        let (f, e) = estimate_epipole(&d_in, &i_in, evidence)?;
                        data_epipole = Some((e, Source::Estimated));
                        (e, Some(f))
                    }
                };
                let idx_in: Vec<usize> = (0..desired.len()).filter(|&i| inliers[i]).collect();
                let three = match input.plane_points {
                    Some(p) => p,
                    None => largest_triangle(desired, &idx_in).ok_or_else(|| {
                        GeometryError::degenerate(
                            "points",
                            "all points are collinear in the desired image",
                        )
                    })?,
                };
                let mut local = [0usize; 3];
                for (slot, &i) in local.iter_mut().zip(&three) {
                    *slot = idx_in.iter().position(|&j| j == i).ok_or_else(|| {
                        GeometryError::invalid(
                            "plane_points",
                            format!("points[{i}] is an outlier and cannot define the plane"),
                        )
                    })?;
                }
                // With F from the data the plane is the one F holds exactly; with the
                // caller's epipole alone, the least-squares plane through it.
                let g = match fundamental {
                    Some(f) => {
                        estimation::plane_homography_of_fundamental(&f, &d_in, &i_in, local)?
                    }
                    None => plane_homography(&d_in, &i_in, &e0, local)?,
                };
                (g, Source::Estimated, Plane::Virtual(three))
            }
        }
    };
    Ok(Reference {
        g0: InitialCollineation::new(g0)?,
        g0_source,
        plane,
        epipole: data_epipole,
        evidence,
        warnings,
    })
}

/// Why the points, judged not coplanar, still do not determine F, if they do not, with
/// the homography to plan with: fewer than 8 of them, every point but the worst-fitting
/// one passing the test of the plane (only one point off it: a plane and a point leave a
/// family of F), or an 8-point system without a single null direction.
fn fundamental_undetermined(
    h: &Mat3,
    desired: &[Point],
    initial: &[Point],
    evidence: Option<&PlaneEvidence>,
) -> Option<(Undetermined, Mat3)> {
    // Judged off the plane, but too few for F: the plane, said (a planar target is not
    // refused for its noise).
    if desired.len() < 8 {
        let matches = desired.len();
        return Some((Undetermined::FewMatches { matches }, *h));
    }
    if evidence.is_some() && desired.len() > coplanarity::MIN_POINTS {
        let worst = (0..desired.len()).max_by(|&a, &b| {
            let e = |j: usize| estimation::homography_sampson_squared(h, &desired[j], &initial[j]);
            e(a).total_cmp(&e(b))
        })?;
        let mut rest = vec![true; desired.len()];
        rest[worst] = false;
        let (d, i) = (kept(desired, &rest), kept(initial, &rest));
        if let Ok(plane) = estimate_homography(&d, &i) {
            if coplanarity::plane_evidence(&plane, &d, &i).is_some_and(|e| e.coplanar) {
                return Some((Undetermined::FewOffPlane { off_plane: 1 }, plane));
            }
        }
    }
    // The test's own F when it fitted one, else the 8-point system alone.
    let conditioning = match evidence.and_then(|e| e.fundamental) {
        Some((_, c)) => Ok(c),
        None => estimation::fundamental_8point_conditioned(desired, initial).map(|(_, c)| c),
    };
    match conditioning {
        Ok(c) if c < estimation::DEGENERATE => Some((Undetermined::IllConditioned, *h)),
        _ => None,
    }
}

/// Stage 4: the collineation path of G0, its decomposition settled by the points on Π
/// (the three of a virtual plane, else the inliers) and the data's epipole.
fn plan_path(
    input: &FeatureInput<'_>,
    reference: &Reference,
    inliers: &[bool],
    desired_h: &[Vec3],
) -> Result<CollineationPath> {
    let on_plane: PointArray<Vec3> = match reference.plane {
        Plane::Virtual(p) => p.iter().map(|&i| desired_h[i]).collect(),
        _ => desired_h
            .iter()
            .zip(inliers)
            .filter_map(|(x, &kept)| kept.then_some(*x))
            .collect(),
    };
    let hints = SelectionHints {
        normal: input.normal_hint,
        epipole: reference.epipole.map(|(e, _)| e),
        desired_points: &on_plane,
    };
    CollineationPath::plan(
        &reference.g0,
        input.motion,
        input.k,
        &hints,
        input.tolerance,
    )
}

/// Stage 5: the epipole the trajectories use: none for a rotation, else the data's, else
/// the decomposition's.
fn trajectory_epipole(
    path: &CollineationPath,
    data: Option<(Vec3, Source)>,
) -> (Option<Vec3>, Option<Source>) {
    if matches!(path.motion(), Motion::Rotation | Motion::None) {
        (None, None)
    } else if let Some((e, s)) = data {
        (Some(e), Some(s))
    } else {
        (
            path.epipole(),
            path.epipole().map(|_| Source::Decomposition),
        )
    }
}

/// Stage 6: βᵢ from the point of x0ᵢ's epipolar line l = e0 × G(0)x*ᵢ nearest to x0ᵢ,
/// where G(0)x*ᵢ + βᵢe0 must project (docs/MATH.md, "β and the image trajectories"), and
/// the residual of each point at t = 0, its distance to that line in pixels. Without an
/// epipole (a plane, a rotation) βᵢ = 0 and the residual is the transfer error.
fn fit_beta(
    g_init: &Mat3,
    epipole: Option<Vec3>,
    desired_h: &[Vec3],
    initial: &[Point],
) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = desired_h.len();
    let mut beta = Vec::with_capacity(n);
    let mut residual_px = Vec::with_capacity(n);
    for (x_star, x0) in desired_h.iter().zip(initial) {
        let x0h = Vec3::new(x0.x, x0.y, 1.0);
        let gx = g_init * x_star;
        let b = match epipole {
            Some(e) => beta_on_line(&gx, &e, &x0h),
            None => 0.0,
        };
        let h = gx + epipole.map_or(Vec3::zeros(), |e| e * b);
        let r = dehomogenize(&h).map_or(f64::INFINITY, |p| (p - x0).norm());
        if !r.is_finite() {
            return Err(GeometryError::degenerate(
                "points",
                "a point maps to infinity at t = 0: G0 does not fit the points",
            ));
        }
        beta.push(b);
        residual_px.push(r);
    }
    Ok((beta, residual_px))
}

/// β with a + βe ∝ m, m the foot of x0 on the line through a and e (geometric, not the
/// algebraic least squares of (a + βe) × x0, which weighs the point by |a + βe| and pulls
/// β toward 0 when e is far); 0 when the line or m is undetermined.
fn beta_on_line(a: &Vec3, e: &Vec3, x0: &Vec3) -> f64 {
    let line = e.cross(a);
    let ll = line.x * line.x + line.y * line.y;
    let m = if ll > 0.0 {
        let s = line.dot(x0) / ll;
        Vec3::new(x0.x - s * line.x, x0.y - s * line.y, 1.0)
    } else {
        *x0
    };
    // m × (a + βe) = 0: two vectors along one direction, β by their ratio.
    let (ma, me) = (m.cross(a), m.cross(e));
    let mm = me.norm_squared();
    if mm > 0.0 && mm.is_finite() {
        -ma.dot(&me) / mm
    } else {
        0.0
    }
}

impl FeaturePlan {
    /// Sample sᵢ*(t) and dsᵢ*/dt (per unit t, or per second when `duration_s` is given),
    /// with visibility when an image size is given.
    pub fn trajectories(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
    ) -> Result<Trajectories> {
        self.trajectories_until(times, duration_s, image_size, Deadline::NONE)
    }

    /// [`FeaturePlan::trajectories`], giving up at `deadline`.
    pub fn trajectories_until(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
    ) -> Result<Trajectories> {
        let n = self.desired_h.len();
        let mut points = Vec::with_capacity(times.len() * n);
        let mut velocities = Vec::with_capacity(times.len() * n);
        let mut depth_ratios = Vec::with_capacity(times.len() * n);
        let visibility = self.sweep(times, duration_s, image_size, deadline, |s| {
            points.extend_from_slice(&s.points);
            velocities.extend_from_slice(&s.velocities);
            depth_ratios.extend_from_slice(&s.depth_ratios);
        })?;
        Ok(Trajectories {
            times: times.iter().collect(),
            point_count: n,
            points,
            velocities,
            depth_ratios,
            visibility,
        })
    }

    /// Every sample computed and checked, none kept: whether the trajectories exist at
    /// every requested time, and their visibility. What an answer written piece by
    /// piece knows before its first byte ([`FeaturePlan::sample_at`] then gives each
    /// sample again, the same to the bit).
    pub fn check(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
    ) -> Result<Option<Visibility>> {
        self.sweep(times, duration_s, image_size, deadline, |_| {})
    }

    /// The number of points sampled.
    pub fn point_count(&self) -> usize {
        self.desired_h.len()
    }

    /// sᵢ*(t) = hᵢ/hᵢ,₃ with hᵢ = G(t) x*ᵢ + βᵢ e(t), its derivative and the depth ratio
    /// hᵢ,₃ = Zᵢ(t)/Z*ᵢ (docs/MATH.md, the image trajectories), of every point at one `t`,
    /// appended to `out`; `per` scales the velocities (1 / duration). On a constrained
    /// path, the same of that path ([`in_view::Imaging`]).
    pub fn sample_at(&self, t: f64, per: f64, out: &mut SampleBuffers) -> Result<()> {
        if let Some(c) = &self.constrained {
            let (imaging, path) = &**c;
            let pose = path.pose(t);
            for i in 0..imaging.point_count() {
                let p = imaging.image(&pose, i);
                out.push(i, t, p.s, [p.v[0] * per, p.v[1] * per], p.depth)?;
            }
            return Ok(());
        }
        let s = self.path.sample(t);
        let e0 = self.epipole.unwrap_or_else(Vec3::zeros);
        let (q, q_dot) = (timing_q(t), timing_q_dot(t));
        let e = e0 * (1.0 - q);
        let e_dot = e0 * (-q_dot);
        let (g, gd) = (&s.g, &s.g_dot);
        for (i, (x, &b)) in self.desired_h.iter().zip(&self.beta).enumerate() {
            // h = G x* + β e(t), ḣ = Ġ x* + β ė (x* has third coordinate 1).
            let hx = g.m11 * x.x + g.m12 * x.y + g.m13 + b * e.x;
            let hy = g.m21 * x.x + g.m22 * x.y + g.m23 + b * e.y;
            let hz = g.m31 * x.x + g.m32 * x.y + g.m33 + b * e.z;
            let dx = gd.m11 * x.x + gd.m12 * x.y + gd.m13 + b * e_dot.x;
            let dy = gd.m21 * x.x + gd.m22 * x.y + gd.m23 + b * e_dot.y;
            let dz = gd.m31 * x.x + gd.m32 * x.y + gd.m33 + b * e_dot.z;
            let near_focal_plane = hz.abs() <= 1e-12 * (hx.abs() + hy.abs() + hz.abs());
            if near_focal_plane || hz.is_nan() {
                return Err(GeometryError::degenerate(
                    "points",
                    format!("points[{i}] reaches the camera's focal plane at t = {t:?}: no image position exists there"),
                ));
            }
            let iz = 1.0 / hz;
            let (x_t, y_t) = (hx * iz, hy * iz);
            let vx = (dx - x_t * dz) * iz * per;
            let vy = (dy - y_t * dz) * iz * per;
            out.push(i, t, [x_t, y_t], [vx, vy], hz)?;
        }
        Ok(())
    }

    /// The speeds at t of the path the samples follow, per unit t: the fastest point's, and
    /// the camera's when there is a pose (docs/MATH.md, "Speed limits").
    pub fn speeds(&self, t: f64, buffers: &mut SampleBuffers) -> Speeds {
        buffers.clear();
        let pixel = match self.sample_at(t, 1.0, buffers) {
            Ok(()) => buffers
                .velocities
                .iter()
                .map(|v| v[0].hypot(v[1]))
                .fold(0.0, f64::max),
            Err(_) => f64::INFINITY,
        };
        let camera = match &self.constrained {
            Some(c) => {
                let p = c.1.pose(t);
                Some((p.omega.norm(), p.b_dot.norm()))
            }
            None => self.path.camera_speeds(t),
        };
        Speeds {
            pixel: Some(pixel),
            rotation: camera.map(|c| c.0),
            translation: camera.map(|c| c.1),
        }
    }

    /// The matches the estimation used: [`FeaturePlan::inliers`] less the duplicates
    /// robust estimation merged (what a replan holds).
    pub fn estimated(&self) -> &[bool] {
        &self.estimated
    }

    /// Whether a constrained path replaced the optimal one ([`FeaturePlan::keep_in_view`]).
    pub fn is_constrained(&self) -> bool {
        self.constrained.is_some()
    }

    /// The plan with the optimal path, whether or not a constrained one replaced it.
    pub fn optimal(&self) -> FeaturePlan {
        FeaturePlan {
            constrained: None,
            ..self.clone()
        }
    }

    /// The camera pose at t of the path the samples follow (needs a decomposition).
    pub fn camera_pose(&self, t: f64) -> Option<CameraPose> {
        match &self.constrained {
            Some(c) => Some(c.1.camera_pose(t)),
            None => self.path.camera_pose(t),
        }
    }

    /// Stage 7, on request: keep every inlier point `margin` px inside an image of `size`
    /// and in front of the camera for every t ([`in_view::keep_in_view`]). When the optimal
    /// path does not, the samples become those of the constrained path.
    pub fn keep_in_view(
        &mut self,
        k: &Intrinsics,
        size: [f64; 2],
        margin: f64,
        deadline: Deadline,
    ) -> Result<InView> {
        if !(margin.is_finite() && margin >= 0.0 && 2.0 * margin < size[0].min(size[1])) {
            return Err(GeometryError::invalid(
                "keep_in_view.margin_px",
                "must be a number ≥ 0 and less than half the image's width and height",
            ));
        }
        let pose = match (self.path.initial_pose(), self.path.motion()) {
            (Some(p), _) => *p,
            (None, Motion::None) => InitialPose {
                rotation: Vec3::zeros(),
                translation: Vec3::zeros(),
                normal: None,
            },
            (None, _) => {
                return Err(GeometryError::NeedsIntrinsics(
                    "keep_in_view needs the camera pose of a decomposition: the plan has none"
                        .into(),
                ))
            }
        };
        let kept: PointArray<usize> = (0..self.desired_h.len())
            .filter(|&i| self.inliers[i])
            .collect();
        let pick = |v: &[f64]| kept.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let desired: Vec<Vec3> = kept.iter().map(|&i| self.desired_h[i]).collect();
        let inliers_only = Imaging::new(
            k,
            &pose,
            self.path.initial(),
            &desired,
            &pick(&self.beta),
            self.epipole,
        );
        let found = in_view::keep_in_view(&inliers_only, size, margin, deadline)?;
        if found.active {
            let all = Imaging::new(
                k,
                &pose,
                self.path.initial(),
                &self.desired_h,
                &self.beta,
                self.epipole,
            );
            self.constrained = Some(Box::new((all, found.path.clone())));
        }
        Ok(found)
    }

    /// Every sample, in order, handed to `sink`, with the visibility of all of them.
    fn sweep(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
        mut sink: impl FnMut(&SampleBuffers),
    ) -> Result<Option<Visibility>> {
        let n = self.desired_h.len();
        let per = duration_s.map_or(1.0, |d| 1.0 / d);
        let mut buffers = SampleBuffers::with_capacity(n);
        let mut margin = f64::INFINITY;
        let mut exits: Vec<Option<f64>> = vec![None; if image_size.is_some() { n } else { 0 }];
        for t in times.iter() {
            deadline.check()?;
            buffers.clear();
            self.sample_at(t, per, &mut buffers)?;
            if let Some([w, hgt]) = image_size {
                for (i, &[x_t, y_t]) in buffers.points.iter().enumerate() {
                    let m = x_t.min(w - x_t).min(y_t).min(hgt - y_t);
                    margin = margin.min(m);
                    if m < 0.0 && exits[i].is_none() {
                        exits[i] = Some(t);
                    }
                }
            }
            sink(&buffers);
        }
        Ok(image_size.map(|_| {
            let exits: Vec<(usize, f64)> = exits
                .iter()
                .enumerate()
                .filter_map(|(i, e)| e.map(|t| (i, t)))
                .collect();
            Visibility {
                inside: exits.is_empty(),
                min_margin_px: margin,
                exits,
            }
        }))
    }
}

/// The samples of one time: every point's position, velocity and depth ratio.
#[derive(Debug, Clone, Default)]
pub struct SampleBuffers {
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub depth_ratios: Vec<f64>,
}

impl SampleBuffers {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            points: Vec::with_capacity(n),
            velocities: Vec::with_capacity(n),
            depth_ratios: Vec::with_capacity(n),
        }
    }

    pub fn clear(&mut self) {
        self.points.clear();
        self.velocities.clear();
        self.depth_ratios.clear();
    }

    /// One point's sample, refused when it is not finite.
    fn push(&mut self, i: usize, t: f64, s: [f64; 2], v: [f64; 2], depth: f64) -> Result<()> {
        if !(s[0] + s[1] + v[0] + v[1] + depth).is_finite() {
            return Err(GeometryError::degenerate(
                "points",
                format!("points[{i}] has no finite image position at t = {t:?}"),
            ));
        }
        self.points.push(s);
        self.velocities.push(v);
        self.depth_ratios.push(depth);
        Ok(())
    }
}

/// Validate an image size.
pub fn check_image_size(size: [f64; 2]) -> Result<[f64; 2]> {
    if size.iter().all(|v| v.is_finite() && *v > 0.0) {
        Ok(size)
    } else {
        Err(GeometryError::invalid(
            "image_size",
            "width and height must be numbers > 0",
        ))
    }
}

/// Validate a duration.
pub fn check_duration(d: Option<f64>) -> Result<Option<f64>> {
    match d {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            Err(GeometryError::invalid("duration_s", "must be a number > 0"))
        }
        other => Ok(other),
    }
}

#[cfg(test)]
pub(super) mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::geometry::uncertainty;

    thread_local! {
        /// How many times this thread fitted the noise model of robust estimation.
        pub static NOISE_FITS: Cell<usize> = const { Cell::new(0) };
    }

    /// 40 matches of a non-planar scene, 4 of them wrong.
    fn matches() -> (Vec<Point>, Vec<Point>) {
        matches_of(40)
    }

    /// `n` matches of a non-planar scene, one in ten wrong.
    fn matches_of(n: usize) -> (Vec<Point>, Vec<Point>) {
        let mut state = 7u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let r = crate::geometry::rotation::exp_so3(&Vec3::new(0.05, -0.1, 0.08));
        let t = Vec3::new(0.1, 0.05, 0.02);
        let k = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        let (mut desired, mut initial) = (Vec::new(), Vec::new());
        for j in 0..n {
            let x = Vec3::new(unit() - 0.5, unit() - 0.5, 2.0 + unit());
            let (a, b) = (k * x, k * (r * x + t));
            desired.push(Point::new(a.x / a.z, a.y / a.z));
            let wrong = if j % 10 == 3 { 40.0 } else { 0.0 };
            initial.push(Point::new(
                b.x / b.z + wrong + 0.3 * (unit() - 0.5),
                b.y / b.z,
            ));
        }
        (desired, initial)
    }

    fn intrinsics() -> Intrinsics {
        let k = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        Intrinsics::new(k, "k").unwrap()
    }

    /// The matches with K, `robust: {}`, and everything else by default.
    fn robust_input<'a>(
        initial: &'a [Point],
        desired: &'a [Point],
        k: &'a Intrinsics,
        deadline: Deadline,
    ) -> FeatureInput<'a> {
        FeatureInput {
            initial,
            desired,
            g0: None,
            epipole: None,
            k: Some(k),
            motion: MotionRequest::Auto,
            normal_hint: None,
            tolerance: 1e-6,
            plane_points: None,
            robust: Some(InlierThreshold::FromNoise),
            coplanar_tolerance_px: None,
            noise_px: None,
            held_inliers: None,
            deadline,
        }
    }

    #[test]
    fn robust_uncertainty_fits_the_noise_model_once_not_per_replan() {
        let (desired, initial) = matches();
        let k = intrinsics();
        let input = robust_input(&initial, &desired, &k, Deadline::NONE);
        NOISE_FITS.with(|c| c.set(0));
        let plan = plan(&input).unwrap();
        assert_eq!(NOISE_FITS.with(Cell::get), 1);
        let evidence = plan.plane_evidence.expect("the data decided the plane");
        let times = Times::evenly(3).unwrap();
        let u = uncertainty::propagate(&input, &plan, &times, evidence.noise_px, Deadline::NONE)
            .unwrap();
        assert_eq!(u.covariances.len(), 3 * 40);
        assert_eq!(
            NOISE_FITS.with(Cell::get),
            1,
            "the 320 replans hold the first plan's inliers"
        );
    }

    #[test]
    fn robust_estimation_and_uncertainty_stop_at_their_deadline() {
        use std::time::{Duration, Instant};
        let k = intrinsics();
        let (desired, initial) = matches_of(20_000);
        let started = Instant::now();
        let deadline = Deadline::at(started + Duration::from_millis(50));
        let input = robust_input(&initial, &desired, &k, deadline);
        assert_eq!(plan(&input).unwrap_err(), GeometryError::DeadlinePassed);
        let late = started.elapsed();
        eprintln!("robust, 20,000 matches: gave up {late:?} after starting, 50 ms allowed");
        assert!(late < Duration::from_millis(150), "robust: {late:?}");
        // 2,000 points: 16,000 replans for uncertainty, each a few milliseconds.
        let (desired, initial) = (&desired[..2000], &initial[..2000]);
        let planned = plan(&FeatureInput {
            initial,
            desired,
            robust: None,
            deadline: Deadline::NONE,
            ..input.clone()
        })
        .unwrap();
        let times = Times::evenly(5).unwrap();
        let started = Instant::now();
        let deadline = Deadline::at(started + Duration::from_millis(50));
        let held = FeatureInput {
            initial,
            desired,
            robust: None,
            ..input.clone()
        };
        let e = uncertainty::propagate(&held, &planned, &times, 0.5, deadline).unwrap_err();
        assert_eq!(e, GeometryError::DeadlinePassed);
        let late = started.elapsed();
        eprintln!("uncertainty, 2,000 points: gave up {late:?} after starting, 50 ms allowed");
        assert!(late < Duration::from_millis(150), "uncertainty: {late:?}");
    }
}

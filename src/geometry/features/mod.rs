//! Feature trajectories in the image (Section 6 of the paper, docs/MATH.md "Features"):
//!
//! hᵢ(t) = G(t) x*ᵢ + βᵢ e(t),  e(t) = (1 − q) e0,  sᵢ*(t) = (hᵢ₁/hᵢ₃, hᵢ₂/hᵢ₃)  (eqs. (24)–(27))
//!
//! with G0, the plane and e0 taken from the request or estimated from matched points,
//! and βᵢ by least squares over all components of (G(0)x*ᵢ + βᵢe0) × x0ᵢ = 0 (docs/MATH.md
//! item 5, in place of eq. (26)).

mod beta;
mod matches;
mod reference;
pub mod request;
mod sampling;
pub mod uncertainty;

pub use crate::geometry::estimation::{InlierThreshold, RobustReport};
pub use reference::largest_triangle;
pub use sampling::{SampleBuffers, Trajectories};

use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::coplanarity::PlaneEvidence;
use crate::geometry::estimation::robust;
use crate::geometry::estimation::Point;
use crate::geometry::in_view::{CameraPath, Imaging};
use crate::geometry::path::collineation::{CollineationPath, MotionRequest};
use crate::geometry::warning::Warning;
use crate::geometry::{Intrinsics, Mat3, PointArray, Vec3};
use beta::{fit_beta, plan_path, trajectory_epipole};
use matches::{check_points, duplicates};
use reference::reference_plane;
use robust::{robust_inliers, subset};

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

#[cfg(test)]
pub(super) mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::geometry::estimation::robust::NOISE_FITS;
    use crate::geometry::Times;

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
        let r = crate::geometry::path::rotation::exp_so3(&Vec3::new(0.05, -0.1, 0.08));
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

//! A /feature-trajectories request, whole, in the core: every stage in order — check,
//! estimate and plan ([`features::plan`](super::plan)), keep the target in view, the
//! uncertainty, the duration under speed limits — and the finiteness every answer is
//! held to.

use crate::geometry::bounds::{finite_or, vector, Bounds};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::coplanarity::PlaneTest;
use crate::geometry::estimation::lines::LineMatch;
use crate::geometry::estimation::{InlierThreshold, Point};
use crate::geometry::features::uncertainty::{self, Uncertainty};
use crate::geometry::features::{self, check_image_size, FeatureInput, FeaturePlan, SampleBuffers};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{Mat3, PointArray};
use crate::geometry::path::collineation::{check_tolerance, MotionRequest, DEFAULT_TOLERANCE};
use crate::geometry::path::speed::{self, SpeedLimits, Timed};
use crate::geometry::times::{Times, Timing};

/// Samples × points of a plan with `uncertainty` (8n replans, each sampled at every time).
pub const MAX_UNCERTAIN_POINT_SAMPLES: usize = 20_000;

/// What a caller asks of the features: the matches, what is known of the scene, the
/// options, the times.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureRequest {
    /// x0ᵢ, initial image.
    pub initial: PointArray<Point>,
    /// x*ᵢ, desired image.
    pub desired: PointArray<Point>,
    /// The lines as given, (initial, desired) points of each: checked by [`plan`].
    pub lines: Vec<([Point; 2], [Point; 2])>,
    pub g0: Option<Mat3>,
    pub epipole: Option<[f64; 3]>,
    pub k: Option<Mat3>,
    pub motion: MotionRequest,
    pub normal_hint: Option<[f64; 3]>,
    pub tolerance: Option<f64>,
    pub plane_points: Option<[usize; 3]>,
    pub robust: Option<InlierThreshold>,
    pub coplanar_tolerance_px: Option<f64>,
    pub noise_px: Option<f64>,
    pub image_size: Option<[f64; 2]>,
    /// `keep_in_view`, with its margin (px).
    pub keep_in_view: Option<f64>,
    pub uncertainty: bool,
    pub limits: Option<SpeedLimits>,
    pub timing: Timing,
}

/// What `keep_in_view` found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    /// Whether the path differs from the optimal one.
    pub active: bool,
    pub cost: f64,
    pub optimal_cost: f64,
    /// cost / optimal cost (1 for an optimal cost of 0).
    pub cost_ratio: f64,
    pub min_margin_px: f64,
    pub min_depth_ratio: f64,
    pub iterations: usize,
}

/// The planned features and how to sample them.
#[derive(Debug, Clone)]
pub struct PlannedFeatures {
    pub plan: FeaturePlan,
    pub times: Times,
    /// The motion's duration: given, or chosen under the speed limits.
    pub duration: Option<f64>,
    pub image_size: Option<[f64; 2]>,
    /// `keep_in_view.margin_px`, when asked.
    pub margin_px: Option<f64>,
    pub constraint: Option<Constraint>,
    pub uncertainty: Option<Uncertainty>,
    pub timed: Option<Timed>,
    pub deadline: Deadline,
}

/// The features of a request, every stage in order.
pub fn plan(req: FeatureRequest, bounds: &Bounds, deadline: Deadline) -> Result<PlannedFeatures> {
    // A line's sample is a point's and a little more.
    let n = req.initial.len() + req.lines.len();
    let (times, mut duration) = req.timing.resolve(bounds.max_samples)?;
    if times.len().saturating_mul(n) > bounds.max_output {
        return Err(GeometryError::invalid(
            "samples",
            format!(
                "samples × features = {} × {n} exceeds the output limit of {}: ask for fewer samples",
                times.len(),
                bounds.max_output
            ),
        ));
    }
    let lines = LineMatch::all(&req.lines)?;
    let k = req.k.map(|k| Intrinsics::new(k, "k")).transpose()?;
    let image_size = req.image_size.map(check_image_size).transpose()?;
    let input = FeatureInput {
        initial: &req.initial,
        desired: &req.desired,
        lines: &lines,
        g0: req.g0,
        epipole: req.epipole.map(|e| vector(e, "epipole")).transpose()?,
        k: k.as_ref(),
        motion: req.motion,
        normal_hint: req
            .normal_hint
            .map(|v| vector(v, "normal_hint"))
            .transpose()?,
        tolerance: check_tolerance(req.tolerance.unwrap_or(DEFAULT_TOLERANCE))?,
        plane_points: req.plane_points,
        robust: req.robust,
        coplanar_tolerance_px: req.coplanar_tolerance_px,
        noise_px: req.noise_px,
        held_inliers: None,
        deadline,
    };
    // What keep_in_view needs is said before anything else can fail for its lack.
    let keep = match (req.keep_in_view, image_size, k.as_ref()) {
        (None, _, _) => None,
        (Some(margin), Some(size), Some(k)) => Some((margin, size, k)),
        (Some(_), size, _) => {
            let missing = if size.is_none() { "image_size" } else { "k" };
            return Err(GeometryError::invalid(
                "keep_in_view",
                format!("keeping the target in view needs `{missing}`: give it"),
            ));
        }
    };
    let mut plan = features::plan(&input)?;
    let constraint = match keep {
        None => None,
        Some((margin, size, k)) => {
            let found = plan.keep_in_view(k, size, margin, deadline)?;
            Some(Constraint {
                active: found.active,
                cost: found.cost,
                optimal_cost: found.optimal_cost,
                cost_ratio: if found.optimal_cost > 0.0 {
                    found.cost / found.optimal_cost
                } else {
                    1.0
                },
                min_margin_px: found.certificate.min_margin_px,
                min_depth_ratio: found.certificate.min_depth,
                iterations: found.iterations,
            })
        }
    };
    let uncertainty = if req.uncertainty {
        Some(uncertainty_of(&input, &plan, &times, deadline)?)
    } else {
        None
    };
    let mut buffers = SampleBuffers::with_capacity(plan.tracked_count());
    let timed = speed::timed(req.limits.as_ref(), duration, deadline, |t| {
        plan.speeds(t, &mut buffers)
    })?;
    if let Some(t) = &timed {
        duration = Some(t.duration_s);
    }
    let finite = plan
        .beta
        .iter()
        .chain(&plan.residual_px)
        .chain(plan.lines.iter().map(|l| &l.residual_px))
        .all(|v| v.is_finite())
        && plan.epipole.is_none_or(|e| e.iter().all(|v| v.is_finite()));
    // G0 comes from the request when given, else from the points.
    let source = if req.g0.is_some() { "g0" } else { "points" };
    finite_or(finite && plan.path.scale().is_finite(), source)?;
    Ok(PlannedFeatures {
        plan,
        times,
        duration,
        image_size,
        margin_px: req.keep_in_view,
        constraint,
        uncertainty,
        timed,
        deadline,
    })
}

/// `uncertainty: true`: the covariances of the optimal path, from the noise the matches
/// show or the caller's; refused where that noise is unknown or the path is a
/// constrained one.
fn uncertainty_of(
    input: &FeatureInput<'_>,
    plan: &FeaturePlan,
    times: &Times,
    deadline: Deadline,
) -> Result<Uncertainty> {
    // The caller's noise, else the noise the matches showed the plane test.
    let shown = plan
        .plane_evidence
        .filter(|e| e.test != PlaneTest::ChiSquareDefault)
        .map(|e| e.noise_px);
    let Some(noise_px) = input.noise_px.or(shown) else {
        return Err(GeometryError::invalid(
            "uncertainty",
            "needs the image noise: give `noise_px`, or at least 10 points for the noise \
             the matches show (no `g0`, no `coplanar_tolerance_px`)",
        ));
    };
    if plan.is_constrained() {
        return Err(GeometryError::invalid(
            "uncertainty",
            "is propagated for the optimal path; this one keeps the target in view \
             (constraint active): ask without `keep_in_view`",
        ));
    }
    // A line costs the replans of two points.
    let tracked = plan.point_count() + 2 * plan.line_count();
    if times.len().saturating_mul(tracked) > MAX_UNCERTAIN_POINT_SAMPLES {
        return Err(GeometryError::invalid(
            "uncertainty",
            format!(
                "at most {MAX_UNCERTAIN_POINT_SAMPLES} point-samples with uncertainty: ask for \
                 fewer samples"
            ),
        ));
    }
    let u = uncertainty::propagate(input, plan, times, noise_px, deadline)?;
    let finite = u
        .covariances
        .iter()
        .chain(&u.line_covariances)
        .flatten()
        .all(|v| v.is_finite())
        && u.pose_sigma
            .iter()
            .flatten()
            .flatten()
            .all(|v| v.is_finite());
    finite_or(finite, "uncertainty")?;
    Ok(u)
}

impl PlannedFeatures {
    /// Every sample computed, none kept: `Ok` when each is finite, and the visibility,
    /// before an answer that is written piece by piece begins.
    pub fn check(&self) -> Result<Option<features::Visibility>> {
        self.plan
            .check(&self.times, self.duration, self.image_size, self.deadline)
    }

    /// Every sample, in memory.
    pub fn trajectories(&self) -> Result<features::Trajectories> {
        self.plan
            .trajectories_until(&self.times, self.duration, self.image_size, self.deadline)
    }

    /// The lines' travelling segments, per sample and line (what a picture draws).
    pub fn line_segments(&self) -> Result<Vec<[[f64; 2]; 2]>> {
        self.plan
            .line_segments_until(&self.times, self.duration, self.deadline)
    }

    /// The optimal path's points under an active constrained one (what a picture overlays).
    pub fn optimal_points(&self) -> Result<Option<Vec<[f64; 2]>>> {
        if !self.constraint.is_some_and(|c| c.active) {
            return Ok(None);
        }
        let tr = self.plan.optimal().trajectories_until(
            &self.times,
            self.duration,
            None,
            self.deadline,
        )?;
        Ok(Some(tr.points))
    }

    /// The sample at t computed into `buffers`, as a streamed answer writes it: the same
    /// computation as [`check`](Self::check)'s, so it succeeds again.
    pub fn sample_into(&self, t: f64, buffers: &mut SampleBuffers) {
        let _ = self
            .plan
            .sample_at(t, self.duration.map_or(1.0, |d| 1.0 / d), buffers);
    }
}

//! POST /feature-trajectories: the image trajectories s*(t) of matched points.

mod render;
pub mod types;

use std::sync::Arc;

use axum::extract::State;
use axum::response::Response;

use crate::api::answer::{self, compute, respond, Answer, LARGE_ANSWER_BYTES};
use crate::api::cost;
use crate::api::encode::{self, Syntax};
use crate::api::errors::ApiError;
use crate::api::extract::{Admitted, ApiBody, RequestDeadline};
use crate::api::negotiate::{self, Accept};
use crate::api::state::AppState;
use crate::api::stream::{Rows, Spliced};
use crate::api::wire::{
    points_of, CameraWire, DecompositionWire, Matrix3, PlanningProblems, Point2, Problem, Triple,
    Vector3,
};
use crate::geometry::bounds::{finite_or, Bounds};
use crate::geometry::deadline::Deadline;
use crate::geometry::estimation::coplanarity::{PlaneEvidence, PlaneTest};
use crate::geometry::estimation::Point;
use crate::geometry::estimation::{InlierThreshold, RobustModel, RobustReport};
use crate::geometry::features::request::{self, Constraint, FeatureRequest, PlannedFeatures};
use crate::geometry::features::uncertainty::Uncertainty;
use crate::geometry::features::{Feature, Plane, SampleBuffers, Source, Visibility};
use crate::geometry::times::Timing;
use types::*;

/// Bytes of JSON per point and sample (position, velocity, depth ratio), and per sample
/// of its camera poses, each a little over the real: the answer's buffer is allocated
/// once, not grown and copied.
const FEATURE_SAMPLE_BYTES: usize = 106;
const FEATURE_CAMERA_BYTES: usize = 256;

impl From<FeatureTrajectoriesRequest> for FeatureRequest {
    fn from(req: FeatureTrajectoriesRequest) -> Self {
        let (initial, desired) = points_of(&req.points);
        let point = |p: &Point2| Point::new(p.0[0], p.0[1]);
        let lines = req
            .lines
            .iter()
            .map(|l| {
                (
                    l.initial.each_ref().map(point),
                    l.desired.each_ref().map(point),
                )
            })
            .collect();
        Self {
            initial,
            desired,
            lines,
            g0: req.g0.as_ref().map(Matrix3::core),
            epipole: req.epipole.map(|v| v.0),
            k: req.k.as_ref().map(Matrix3::core),
            motion: req.motion.into(),
            normal_hint: req.normal_hint.map(|v| v.0),
            tolerance: req.tolerance,
            plane_points: req.plane_points.map(|p| p.0),
            robust: req.robust.map(|r| {
                r.threshold_px
                    .map_or(InlierThreshold::FromNoise, InlierThreshold::Pixels)
            }),
            coplanar_tolerance_px: req.coplanar_tolerance_px,
            noise_px: req.noise_px,
            image_size: req.image_size.map(|s| s.0),
            keep_in_view: req.keep_in_view.map(|k| k.margin_px),
            uncertainty: req.uncertainty,
            limits: req.limits.map(Into::into),
            timing: Timing {
                samples: req.samples,
                times: req.times,
                times_s: req.times_s,
                duration_s: req.duration_s,
            },
        }
    }
}

impl From<&Visibility> for VisibilityWire {
    fn from(v: &Visibility) -> Self {
        Self {
            inside: v.inside,
            min_margin_px: v.min_margin_px,
            exits: v
                .exits
                .iter()
                .map(|&(feature, t)| match feature {
                    Feature::Point(i) => ExitWire {
                        point: Some(i),
                        line: None,
                        t,
                    },
                    Feature::Line(j) => ExitWire {
                        point: None,
                        line: Some(j),
                        t,
                    },
                })
                .collect(),
        }
    }
}

impl From<PlaneEvidence> for PlaneEvidenceWire {
    fn from(e: PlaneEvidence) -> Self {
        Self {
            test: match e.test {
                PlaneTest::Fisher => PlaneTestWire::Fisher,
                PlaneTest::FisherCalibrated => PlaneTestWire::FisherCalibrated,
                PlaneTest::PairedCalibrated => PlaneTestWire::PairedCalibrated,
                PlaneTest::ChiSquareGiven => PlaneTestWire::ChiSquare,
                PlaneTest::ChiSquareDefault => PlaneTestWire::ChiSquareDefault,
            },
            noise_px: e.noise_px,
            homography_rms_px: e.homography_rms_px,
            fundamental_rms_px: e.fundamental_rms_px,
            statistic: e.statistic,
            critical: e.critical,
            coplanar: e.coplanar,
        }
    }
}

impl From<RobustReport> for RobustWire {
    fn from(r: RobustReport) -> Self {
        Self {
            threshold_px: r.threshold_px,
            noise_px: r.noise_px,
            duplicates_merged: r.merged,
            model: match r.model {
                RobustModel::Homography => RobustModelWire::Homography,
                RobustModel::PlaneAndParallax => RobustModelWire::PlaneAndParallax,
                RobustModel::Fundamental => RobustModelWire::Fundamental,
            },
        }
    }
}

impl From<Constraint> for ConstraintWire {
    fn from(c: Constraint) -> Self {
        Self {
            active: c.active,
            cost: c.cost,
            optimal_cost: c.optimal_cost,
            cost_ratio: c.cost_ratio,
            min_margin_px: c.min_margin_px,
            min_depth_ratio: c.min_depth_ratio,
            iterations: c.iterations,
        }
    }
}

/// The covariances per sample and point, as the answer nests them.
fn uncertainty_wire(u: Uncertainty, points: usize, lines: usize) -> UncertaintyWire {
    UncertaintyWire {
        noise_px: u.noise_px,
        covariances: u
            .covariances
            .chunks(points.max(1))
            .map(<[_]>::to_vec)
            .collect(),
        line_covariances: u
            .line_covariances
            .chunks(lines.max(1))
            .map(<[_]>::to_vec)
            .collect(),
        camera_sigma: u.pose_sigma,
    }
}

fn epipole_source(s: Source) -> EpipoleSource {
    match s {
        Source::Given => EpipoleSource::Given,
        Source::Estimated => EpipoleSource::Estimated,
        Source::Decomposition => EpipoleSource::Decomposition,
    }
}

/// A planned answer, before its samples are written: each is computed when it is
/// written, from the plan.
pub struct FeatureAnswer {
    /// The answer with no samples.
    head: FeatureTrajectoriesResponse,
    planned: PlannedFeatures,
}

impl From<PlannedFeatures> for FeatureAnswer {
    fn from(mut planned: PlannedFeatures) -> Self {
        let (n, m) = (planned.plan.point_count(), planned.plan.line_count());
        let plan = &mut planned.plan;
        let head = FeatureTrajectoriesResponse {
            motion: plan.path.motion().into(),
            g0: Matrix3::from_core(plan.path.initial()),
            g0_source: match plan.g0_source {
                Source::Given => G0Source::Given,
                _ => G0Source::Estimated,
            },
            plane: match plan.plane {
                Plane::Given => PlaneKind::Given,
                Plane::Coplanar => PlaneKind::Coplanar,
                Plane::Virtual(_) => PlaneKind::Virtual,
            },
            plane_points: match plan.plane {
                Plane::Virtual(p) => Some(Triple(p)),
                _ => None,
            },
            plane_evidence: plan.plane_evidence.map(Into::into),
            robust: plan.robust.map(Into::into),
            scale: plan.path.scale(),
            epipole: plan.epipole.as_ref().map(Vector3::from_core),
            epipole_source: plan.epipole_source.map(epipole_source),
            // β stays in the plan too, which samples with it; the rest is moved.
            beta: plan.beta[..n].to_vec(),
            residual_px: std::mem::take(&mut plan.residual_px),
            inliers: std::mem::take(&mut plan.inliers),
            line_beta: plan.lines.iter().map(|l| l.beta).collect(),
            line_residual_px: plan.lines.iter().map(|l| l.residual_px).collect(),
            line_inliers: plan.lines.iter().map(|l| l.inlier).collect(),
            // Known once the samples are: `FeatureAnswer::data`.
            visibility: None,
            samples: FeatureSamples {
                duration_s: planned.duration,
                point_count: n,
                line_count: m,
                ..FeatureSamples::default()
            },
            camera: plan.camera_pose(0.0).map(|_| Vec::new()),
            constraint: planned.constraint.map(Into::into),
            limits: planned.timed.map(Into::into),
            uncertainty: planned
                .uncertainty
                .take()
                .map(|u| uncertainty_wire(u, n, m)),
            decomposition: plan.path.decomposition().map(DecompositionWire::from),
            warnings: plan
                .warnings
                .iter()
                .chain(plan.path.warnings())
                .map(ToString::to_string)
                .collect(),
        };
        Self { head, planned }
    }
}

impl FeatureAnswer {
    /// The whole answer, every sample in memory (for small answers, CSV and SVG).
    pub fn response(&self) -> Result<FeatureTrajectoriesResponse, ApiError> {
        let tr = self.planned.trajectories()?;
        let mut full = self.head.clone();
        full.visibility = tr.visibility.as_ref().map(VisibilityWire::from);
        full.camera = full
            .camera
            .map(|_| tr.times.iter().filter_map(|&t| self.camera(t)).collect());
        full.samples = FeatureSamples {
            times: tr.times,
            duration_s: self.planned.duration,
            point_count: tr.point_count,
            points: tr.points,
            velocities: tr.velocities,
            depth_ratios: tr.depth_ratios,
            line_count: tr.line_count,
            lines: tr.lines,
            line_velocities: tr.line_velocities,
            line_depth_ratios: tr.line_depth_ratios,
        };
        Ok(full)
    }

    fn camera(&self, t: f64) -> Option<CameraWire> {
        let pose = self.planned.plan.camera_pose(t)?;
        Some(CameraWire::at(t, self.planned.duration, &pose))
    }

    /// The answer in one buffer: JSON by serde, CBOR with the samples and poses spliced
    /// into the rest, each by [`encode::write_item`].
    fn whole(self, syntax: Syntax) -> Result<Response, ApiError> {
        let mut full = self.response()?;
        let n = self.planned.plan.point_count() + 2 * self.planned.plan.line_count();
        let expected = self.planned.times.len() * (n * FEATURE_SAMPLE_BYTES + FEATURE_CAMERA_BYTES);
        if syntax == Syntax::Json {
            let mut bytes = Vec::with_capacity(2048 + expected);
            encode::write_json(&mut bytes, &full);
            return Ok(answer::answer_bytes(syntax, bytes));
        }
        let samples = std::mem::take(&mut full.samples);
        let camera = full.camera.as_mut().map(std::mem::take);
        let mut template = Vec::with_capacity(2048);
        let head = encode::write(syntax, &mut template, &full);
        let keys = ["samples", "camera"];
        let spliced = Spliced::new(
            syntax,
            template,
            &keys,
            samples.times.len(),
            |key, k, out| match (key, &camera) {
                (1, Some(c)) => encode::write_item(syntax, out, &c[k]),
                _ => encode::write_item(syntax, out, &samples.view(k)),
            },
        );
        let (bytes, written) = spliced.collect_all(expected);
        finite_or(!head.and(written).non_finite, "points")?;
        Ok(answer::answer_bytes(syntax, bytes))
    }
}

/// The sample at `t`, computed into `buffers` as a streamed answer writes it.
fn view_at<'b>(
    planned: &PlannedFeatures,
    t: f64,
    buffers: &'b mut SampleBuffers,
) -> SampleView<'b> {
    planned.sample_into(t, buffers);
    SampleView {
        t,
        time_s: planned.duration.map(|d| t * d),
        points: buffers.points(),
        velocities: buffers.velocities(),
        depth_ratios: buffers.depth_ratios(),
        lines: &buffers.lines,
        line_velocities: &buffers.line_velocities,
        line_depth_ratios: &buffers.line_depth_ratios,
    }
}

impl Answer for FeatureAnswer {
    /// Streamed once every sample has been checked ([`PlannedFeatures::check`], which also
    /// gives the visibility the answer's head needs).
    fn data(mut self, syntax: Syntax, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            return self.whole(syntax);
        }
        let visibility = self.planned.check()?;
        self.head.visibility = visibility.as_ref().map(VisibilityWire::from);
        let mut template = Vec::with_capacity(1024);
        let head = encode::write(syntax, &mut template, &self.head);
        finite_or(!head.non_finite, "points")?;
        let mut buffers =
            SampleBuffers::with_capacity(self.planned.plan.tracked_count()).without_line_ends();
        let len = self.planned.times.len();
        let keys = ["samples", "camera"];
        let spliced = Spliced::new(syntax, template, &keys, len, move |key, k, out| {
            let t = self.planned.times.at(k);
            if key == 1 {
                return encode::write_item(syntax, out, &self.camera(t));
            }
            encode::write_item(syntax, out, &view_at(&self.planned, t, &mut buffers))
        });
        Ok(answer::streamed(syntax, spliced))
    }

    fn table(self, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            return Ok(answer::table(render::features_csv(&self.response()?)));
        }
        self.planned.check()?;
        let lines = self.planned.plan.line_count() > 0;
        let header = render::features_csv_header(self.planned.duration.is_some(), lines);
        let mut buffers =
            SampleBuffers::with_capacity(self.planned.plan.tracked_count()).without_line_ends();
        let rows = Rows::new(header, self.planned.times.len(), move |k, out| {
            let view = view_at(&self.planned, self.planned.times.at(k), &mut buffers);
            let head = &self.head;
            render::features_csv_rows(out, &view, &head.beta, &head.inliers, &head.line_inliers);
        });
        Ok(answer::streamed_table(rows))
    }

    fn point_samples(&self) -> usize {
        self.planned
            .times
            .len()
            .saturating_mul(self.planned.plan.point_count() + self.planned.plan.line_count())
    }

    /// The image plane; under `keep_in_view`, the margin, and the optimal path under an
    /// active constrained one.
    fn picture(&self) -> Result<String, ApiError> {
        let overlay = render::InViewOverlay {
            margin_px: self.planned.margin_px,
            optimal: self.planned.optimal_points()?,
            segments: if self.planned.plan.line_count() > 0 {
                self.planned.line_segments()?
            } else {
                Vec::new()
            },
        };
        Ok(render::trajectories_svg(
            &self.response()?,
            self.planned.image_size,
            &overlay,
        ))
    }
}

/// The answer to a request: the core's plan, not yet written.
pub fn answer(
    req: FeatureRequest,
    bounds: &Bounds,
    deadline: Deadline,
) -> Result<FeatureAnswer, ApiError> {
    Ok(request::plan(req, bounds, deadline)?.into())
}

/// Plan the image trajectories s*(t) of matched points.
#[utoipa::path(
    post,
    path = "/feature-trajectories",
    tag = "planning",
    request_body(content((FeatureTrajectoriesRequest = "application/json"), (FeatureTrajectoriesRequest = "application/cbor"))),
    responses(
        (status = 200, description = "Trajectories, velocities, β: JSON, or with `Accept` an SVG of the image \
            plane, a CSV with one row per sample and point, or the JSON answer's structure in CBOR",
            content((FeatureTrajectoriesResponse = "application/json"), (String = "image/svg+xml"), (String = "text/csv"), (FeatureTrajectoriesResponse = "application/cbor"))),
        (status = 422, description = "Invalid or degenerate input, or output over the limit", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    )
)]
pub async fn post_feature_trajectories(
    State(state): State<Arc<AppState>>,
    Admitted(mut ticket): Admitted,
    RequestDeadline(deadline): RequestDeadline,
    accept: Accept,
    ApiBody(req): ApiBody<FeatureTrajectoriesRequest>,
) -> Result<Response, ApiError> {
    let repr = negotiate::choose(&accept, true)?;
    let req = FeatureRequest::from(req);
    // keep_in_view, robust and uncertainty are long whatever the answer's size.
    let heavy = req.keep_in_view.is_some() || req.robust.is_some() || req.uncertainty;
    let large = req
        .timing
        .count()
        .saturating_mul(req.initial.len() + 2 * req.lines.len())
        .saturating_mul(FEATURE_SAMPLE_BYTES)
        > LARGE_ANSWER_BYTES;
    let (bytes, field) = cost::features(&req, repr, large);
    ticket.reserve(bytes, field)?;
    let bounds = state.limits.bounds();
    compute(large || heavy, ticket, move || {
        respond(repr, answer(req, &bounds, deadline)?, large)
    })
    .await
}

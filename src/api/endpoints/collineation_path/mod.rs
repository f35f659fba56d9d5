//! POST /collineation-path: the optimal path G(t) of an initial collineation G0.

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
use crate::api::wire::{CameraWire, DecompositionWire, Matrix3, PlanningProblems, Problem};
use crate::geometry::bounds::{finite_or, Bounds};
use crate::geometry::deadline::Deadline;
use crate::geometry::path::request::{self, PathPlan, PathRequest};
use crate::geometry::times::Timing;
use types::{CollineationPathRequest, CollineationPathResponse, PathSampleWire};

/// Bytes of JSON per sample (G, Ġ and the camera pose), a little over the real: the
/// answer's buffer is allocated once, not grown and copied.
const PATH_SAMPLE_BYTES: usize = 800;

impl From<CollineationPathRequest> for PathRequest {
    fn from(req: CollineationPathRequest) -> Self {
        Self {
            g0: req.g0.core(),
            motion: req.motion.into(),
            k: req.k.as_ref().map(Matrix3::core),
            normal_hint: req.normal_hint.map(|v| v.0),
            epipole: req.epipole.map(|v| v.0),
            tolerance: req.tolerance,
            timing: Timing {
                samples: req.samples,
                times: req.times,
                times_s: req.times_s,
                duration_s: req.duration_s,
            },
            limits: req.limits.map(Into::into),
        }
    }
}

/// A planned answer, before its samples are written: each is computed when it is
/// written, from the plan.
pub struct PathAnswer {
    /// The answer with no samples (and no camera poses).
    head: CollineationPathResponse,
    plan: PathPlan,
}

impl From<PathPlan> for PathAnswer {
    fn from(plan: PathPlan) -> Self {
        let path = &plan.path;
        let head = CollineationPathResponse {
            motion: path.motion().into(),
            scale: path.scale(),
            rotation_angle: path.rotation_angle(),
            fit_residual: path.fit_residual(),
            decomposition: path.decomposition().map(DecompositionWire::from),
            samples: Vec::new(),
            camera: plan.has_camera.then(Vec::new),
            limits: plan.timed.map(Into::into),
            warnings: path.warnings().iter().map(ToString::to_string).collect(),
        };
        Self { head, plan }
    }
}

impl PathAnswer {
    fn sample(&self, t: f64) -> PathSampleWire {
        PathSampleWire::at(&self.plan.sample(t), self.plan.duration)
    }

    fn camera(&self, t: f64) -> Option<CameraWire> {
        Some(CameraWire::at(t, self.plan.duration, &self.plan.camera(t)?))
    }

    /// The whole answer, every sample in memory (for CSV and SVG); 422 when a number
    /// would not be finite.
    pub fn response(&self) -> Result<CollineationPathResponse, ApiError> {
        let (times, duration) = (self.plan.times.iter(), self.plan.duration);
        let mut finite = true;
        let samples = times
            .clone()
            .map(|t| {
                let s = self.plan.sample(t);
                finite &= s.is_finite();
                PathSampleWire::at(&s, duration)
            })
            .collect();
        let camera = self.head.camera.as_ref().map(|_| {
            times
                .filter_map(|t| {
                    let pose = self.plan.camera(t)?;
                    finite &= pose.is_finite();
                    Some(CameraWire::at(t, duration, &pose))
                })
                .collect()
        });
        finite_or(finite, "g0")?;
        Ok(CollineationPathResponse {
            samples,
            camera,
            ..self.head.clone()
        })
    }

    /// The answer in one buffer, each sample checked as it is written.
    fn whole(self, syntax: Syntax, template: Vec<u8>) -> Result<Response, ApiError> {
        let len = self.plan.times.len();
        let duration = self.plan.duration;
        // serde_json writes a NaN as null, so JSON checks each number; the CBOR writer
        // notes a non-finite one itself.
        let json = syntax == Syntax::Json;
        let finite = std::cell::Cell::new(true);
        let keys = ["samples", "camera"];
        let spliced = Spliced::new(syntax, template, &keys, len, |key, k, out| {
            let t = self.plan.times.at(k);
            if key == 0 {
                let s = self.plan.sample(t);
                if json {
                    finite.set(finite.get() && s.is_finite());
                }
                return encode::write_item(syntax, out, &PathSampleWire::at(&s, duration));
            }
            let pose = self.plan.camera(t);
            if json {
                finite.set(finite.get() && pose.is_none_or(|p| p.is_finite()));
            }
            let camera = pose.map(|p| CameraWire::at(t, duration, &p));
            encode::write_item(syntax, out, &camera)
        });
        let (bytes, written) = spliced.collect_all(len * PATH_SAMPLE_BYTES);
        finite_or(finite.get() && !written.non_finite, "g0")?;
        Ok(answer::answer_bytes(syntax, bytes))
    }
}

impl Answer for PathAnswer {
    fn data(self, syntax: Syntax, streamed: bool) -> Result<Response, ApiError> {
        let mut template = Vec::with_capacity(1024);
        let head = encode::write(syntax, &mut template, &self.head);
        finite_or(!head.non_finite, "g0")?;
        if !streamed {
            return self.whole(syntax, template);
        }
        self.plan.check()?;
        let len = self.plan.times.len();
        let spliced = Spliced::new(
            syntax,
            template,
            &["samples", "camera"],
            len,
            move |key, k, out| {
                let t = self.plan.times.at(k);
                match key {
                    0 => encode::write_item(syntax, out, &self.sample(t)),
                    _ => encode::write_item(syntax, out, &self.camera(t)),
                }
            },
        );
        Ok(answer::streamed(syntax, spliced))
    }

    fn table(self, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            return Ok(answer::table(render::path_csv(&self.response()?)));
        }
        self.plan.check()?;
        let timed = self.plan.duration.is_some() && !self.plan.times.is_empty();
        let header = render::path_csv_header(timed, self.head.camera.is_some());
        let rows = Rows::new(header, self.plan.times.len(), move |k, out| {
            let t = self.plan.times.at(k);
            let camera = self.head.camera.as_ref().and_then(|_| self.camera(t));
            render::path_csv_row(out, &self.sample(t), camera.as_ref());
        });
        Ok(answer::streamed_table(rows))
    }

    fn point_samples(&self) -> usize {
        self.plan.times.len()
    }

    fn picture(&self) -> Result<String, ApiError> {
        Ok(render::camera_svg(&self.response()?))
    }
}

/// The answer to a request: the core's plan, not yet written.
pub fn answer(
    req: PathRequest,
    bounds: &Bounds,
    deadline: Deadline,
) -> Result<PathAnswer, ApiError> {
    Ok(request::plan(req, bounds, deadline)?.into())
}

/// Plan the optimal collineation path G(t) for an initial collineation G0.
#[utoipa::path(
    post,
    path = "/collineation-path",
    tag = "planning",
    request_body(content((CollineationPathRequest = "application/json"), (CollineationPathRequest = "application/cbor"))),
    responses(
        (status = 200, description = "The path G(t), sampled: JSON, or with `Accept` an SVG of the camera \
            trajectory in F* (needs `k`), a CSV with one row per sample, or the JSON answer's structure in CBOR",
            content((CollineationPathResponse = "application/json"), (String = "image/svg+xml"), (String = "text/csv"), (CollineationPathResponse = "application/cbor"))),
        (status = 422, description = "Invalid or degenerate input", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    )
)]
pub async fn post_collineation_path(
    State(state): State<Arc<AppState>>,
    Admitted(mut ticket): Admitted,
    RequestDeadline(deadline): RequestDeadline,
    accept: Accept,
    ApiBody(req): ApiBody<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    let repr = negotiate::choose(&accept, req.k.is_some())?;
    let req = PathRequest::from(req);
    let samples = req.timing.count();
    let large = samples.saturating_mul(PATH_SAMPLE_BYTES) > LARGE_ANSWER_BYTES;
    ticket.reserve(cost::path(samples, repr, large), "samples")?;
    let bounds = state.limits.bounds();
    compute(large, ticket, move || {
        respond(repr, answer(req, &bounds, deadline)?, large)
    })
    .await
}

//! The three endpoints: translate wire types into core calls and core results into
//! wire types. No geometry here.

use std::sync::Arc;

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use nalgebra::Vector2;

use super::admission::Ticket;
use super::cost;
use super::errors::{bare_status, ApiError};
use super::extract::{Admitted, ApiBody, RequestDeadline};
use super::negotiate::{self, Accept};
use super::render;
use super::state::{AppState, Limits};
use super::stream::{self, Rows, Spliced, Syntax};
use super::types::*;
use crate::geometry::estimation::coplanarity::PlaneTest;
use crate::geometry::features::uncertainty;
use crate::geometry::features::{self, FeatureInput, FeaturePlan, InlierThreshold, SampleBuffers};
use crate::geometry::path::decomposition::{Decomposition, SelectionReason};
use crate::geometry::path::speed::{self, Binding, SpeedLimits, Speeds};
use crate::geometry::sensitivity::{self, Probe};
use crate::geometry::{
    self as core, CameraPose, CollineationPath, Deadline, InitialCollineation, Intrinsics, Mat3,
    PointArray, SelectionHints, Times, Vec3,
};

/// Default relative tolerance of `motion = auto`.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;
/// Default number of samples.
pub const DEFAULT_SAMPLES: u64 = 11;
/// Answers expected larger than this are computed off the async workers and written
/// piece by piece (`api/stream.rs`); smaller ones inline, whole. (Writing 1 MiB of JSON
/// takes about 3 ms; a client that does not read holds at most this much.)
const LARGE_ANSWER_BYTES: usize = 1 << 20;
/// Bytes of JSON per sample of a /collineation-path answer (G, Ġ and the camera pose),
/// per point and sample of a /feature-trajectories answer (position, velocity, depth
/// ratio), and per sample of its camera poses, each a little over the real: the answer's
/// buffer is allocated once, not grown and copied.
const PATH_SAMPLE_BYTES: usize = 800;
const FEATURE_SAMPLE_BYTES: usize = 106;
const FEATURE_CAMERA_BYTES: usize = 256;
/// Samples × points of a plan with `uncertainty` (8n replans, each sampled at every time).
const MAX_UNCERTAIN_POINT_SAMPLES: usize = 20_000;
/// /validate work (samples × probe points × calibrations planned) computed off the async
/// workers beyond this.
const LARGE_VALIDATION: usize = 20_000;

pub(crate) fn mat(m: &Matrix3) -> Mat3 {
    Mat3::from_row_slice(&[
        m.0[0][0], m.0[0][1], m.0[0][2], m.0[1][0], m.0[1][1], m.0[1][2], m.0[2][0], m.0[2][1],
        m.0[2][2],
    ])
}

pub(crate) fn wire_mat(m: &Mat3) -> Matrix3 {
    Matrix3([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ])
}

fn wire_vec(v: &Vec3) -> Vector3 {
    Vector3([v.x, v.y, v.z])
}

fn vec_of(v: &Vector3, field: &str) -> Result<Vec3, ApiError> {
    if v.0.iter().all(|x| x.is_finite()) {
        Ok(Vec3::new(v.0[0], v.0[1], v.0[2]))
    } else {
        Err(ApiError::field(
            field,
            "every entry must be a finite number",
        ))
    }
}

fn motion_request(m: MotionRequest) -> core::MotionRequest {
    match m {
        MotionRequest::Auto => core::MotionRequest::Auto,
        MotionRequest::Rotation => core::MotionRequest::Rotation,
        MotionRequest::Translation => core::MotionRequest::Translation,
        MotionRequest::General => core::MotionRequest::General,
    }
}

fn wire_motion(m: core::Motion) -> Motion {
    match m {
        core::Motion::None => Motion::None,
        core::Motion::Rotation => Motion::Rotation,
        core::Motion::Translation => Motion::Translation,
        core::Motion::General => Motion::General,
    }
}

/// The timing fields of a request.
pub(crate) struct Timing<'a> {
    pub samples: Option<u64>,
    pub times: Option<&'a [f64]>,
    pub times_s: Option<&'a [f64]>,
    pub duration_s: Option<f64>,
}

impl Timing<'_> {
    /// How many samples it asks for, before validation (for [`compute`]'s choice).
    pub(crate) fn count(&self) -> usize {
        self.times.or(self.times_s).map_or_else(
            || usize::try_from(self.samples.unwrap_or(DEFAULT_SAMPLES)).unwrap_or(usize::MAX),
            <[f64]>::len,
        )
    }
}

/// The sample times: `samples`, `times` (unit t) or `times_s` (seconds, with
/// `duration_s`), one of them, within the sample limit.
pub(crate) fn timing(timing: &Timing<'_>, max_samples: usize) -> Result<Times, ApiError> {
    let given = [
        ("samples", timing.samples.is_some()),
        ("times", timing.times.is_some()),
        ("times_s", timing.times_s.is_some()),
    ];
    let mut named = given
        .iter()
        .filter(|(_, given)| *given)
        .map(|(name, _)| *name);
    if let (Some(first), Some(second)) = (named.next(), named.next()) {
        return Err(ApiError::field(
            second,
            format!("give one of `samples`, `times` and `times_s`: `{first}` is given too"),
        ));
    }
    let too_many =
        |field: &str| ApiError::field(field, format!("at most {max_samples} times per request"));
    if let Some(times) = timing.times {
        if times.len() > max_samples {
            return Err(too_many("times"));
        }
        return Ok(Times::from_list(times.to_vec())?);
    }
    if let Some(seconds) = timing.times_s {
        if seconds.len() > max_samples {
            return Err(too_many("times_s"));
        }
        let duration = features::check_duration(timing.duration_s)?.ok_or_else(|| {
            ApiError::field(
                "times_s",
                "times in seconds need `duration_s`, the whole motion's",
            )
        })?;
        if let Some((i, s)) = seconds
            .iter()
            .enumerate()
            .find(|(_, s)| !(0.0..=duration).contains(*s))
        {
            return Err(ApiError::field(
                format!("times_s[{i}]"),
                format!("{s:?} is outside [0, duration_s] = [0, {duration:?}]"),
            ));
        }
        // The last second is the end exactly, whatever the division rounds to.
        let times = seconds
            .iter()
            .map(|s| {
                if *s == duration {
                    1.0
                } else {
                    (s / duration).min(1.0)
                }
            })
            .collect();
        return Ok(Times::from_list(times)?);
    }
    let n = timing.samples.unwrap_or(DEFAULT_SAMPLES);
    if n > max_samples as u64 {
        return Err(ApiError::field(
            "samples",
            format!("at most {max_samples} samples per request, got {n}"),
        ));
    }
    Ok(Times::evenly(n as usize)?)
}

fn intrinsics(k: Option<&Matrix3>, field: &str) -> Result<Option<Intrinsics>, ApiError> {
    k.map(|k| Intrinsics::new(mat(k), field))
        .transpose()
        .map_err(ApiError::from)
}

fn tolerance(t: Option<f64>) -> Result<f64, ApiError> {
    Ok(core::path::collineation::check_tolerance(
        t.unwrap_or(DEFAULT_TOLERANCE),
    )?)
}

fn decomposition_wire(d: &Decomposition) -> DecompositionWire {
    let c = d.chosen();
    DecompositionWire {
        rotation: wire_vec(&c.rotation_vector),
        translation: wire_vec(&c.translation),
        normal: wire_vec(&c.normal),
        ambiguous: d.ambiguous,
        selected: d.selected,
        reason: match d.reason {
            SelectionReason::Unique => DecompositionReason::Unique,
            SelectionReason::NormalHint => DecompositionReason::NormalHint,
            SelectionReason::Epipole => DecompositionReason::Epipole,
            SelectionReason::ClosestToOpticalAxis => DecompositionReason::ClosestToOpticalAxis,
        },
        candidates: d
            .candidates
            .iter()
            .map(|c| CandidateWire {
                rotation: wire_vec(&c.rotation_vector),
                translation: wire_vec(&c.translation),
                normal: wire_vec(&c.normal),
            })
            .collect(),
    }
}

/// 422 naming `field` (the input the plan came from) when a computed number is not finite.
fn finite_or_422(ok: bool, field: &str) -> Result<(), ApiError> {
    if ok {
        Ok(())
    } else {
        Err(ApiError::field(
            field,
            format!(
                "the plan leaves the range of finite numbers for this input \
                 (`{field}` is too close to degenerate)"
            ),
        ))
    }
}

/// A planned /collineation-path answer, before its samples are written: each is
/// computed when it is written, from the path.
pub struct PathAnswer {
    /// The answer with no samples (and no camera poses).
    head: CollineationPathResponse,
    path: CollineationPath,
    times: Times,
    duration: Option<f64>,
    deadline: Deadline,
}

/// Every number of a sample is finite.
fn finite_sample(s: &PathSampleWire) -> bool {
    s.g.0
        .iter()
        .chain(&s.g_dot.0)
        .flatten()
        .all(|v| v.is_finite())
}

fn finite_camera(c: &CameraWire) -> bool {
    [c.rotation, c.translation, c.centre]
        .iter()
        .all(|v| v.0.iter().all(|x| x.is_finite()))
}

impl PathAnswer {
    fn sample(&self, t: f64) -> PathSampleWire {
        let s = self.path.sample(t);
        let per = self.duration.map_or(1.0, |d| 1.0 / d);
        PathSampleWire {
            t,
            time_s: self.duration.map(|d| t * d),
            q: s.q,
            g: wire_mat(&s.g),
            g_dot: wire_mat(&(s.g_dot * per)),
        }
    }

    fn camera(&self, t: f64) -> Option<CameraWire> {
        Some(camera_wire(t, self.duration, &self.path.camera_pose(t)?))
    }

    /// The whole answer, every sample in memory (for CSV and SVG); 422 when a number
    /// would not be finite.
    pub fn response(&self) -> Result<CollineationPathResponse, ApiError> {
        let times = self.times.iter();
        let full = CollineationPathResponse {
            samples: times.clone().map(|t| self.sample(t)).collect(),
            camera: self
                .head
                .camera
                .as_ref()
                .map(|_| times.filter_map(|t| self.camera(t)).collect()),
            ..self.head.clone()
        };
        let finite = full.samples.iter().all(finite_sample)
            && full.camera.iter().flatten().all(finite_camera);
        finite_or_422(finite, "g0")?;
        Ok(full)
    }

    /// Every sample computed, none kept: that each is finite, before an answer that is
    /// written piece by piece begins.
    fn check(&self) -> Result<(), ApiError> {
        for t in self.times.iter() {
            self.deadline.check()?;
            let finite =
                finite_sample(&self.sample(t)) && self.camera(t).is_none_or(|c| finite_camera(&c));
            finite_or_422(finite, "g0")?;
        }
        Ok(())
    }

    /// The samples a picture of it draws.
    pub fn point_samples(&self) -> usize {
        self.times.len()
    }

    /// The table, whole, or `streamed` row by row once every sample has been checked.
    pub fn csv(self, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            return Ok(negotiate::table(render::path_csv(&self.response()?)));
        }
        self.check()?;
        let timed = self.duration.is_some() && !self.times.is_empty();
        let header = render::path_csv_header(timed, self.head.camera.is_some());
        let rows = Rows::new(header, self.times.len(), move |k, out| {
            let t = self.times.at(k);
            let camera = self.head.camera.as_ref().and_then(|_| self.camera(t));
            render::path_csv_row(out, &self.sample(t), camera.as_ref());
        });
        Ok(negotiate::streamed_table(rows))
    }

    /// The answer in `syntax`: in one buffer, checked as it is written, or `streamed`
    /// piece by piece once every sample has been checked.
    pub fn serialized(self, syntax: Syntax, streamed: bool) -> Result<Response, ApiError> {
        let mut template = Vec::with_capacity(1024);
        let head = stream::write(syntax, &mut template, &self.head);
        finite_or_422(!head.non_finite, "g0")?;
        let len = self.times.len();
        let keys = ["samples", "camera"];
        if !streamed {
            // serde_json writes a NaN as null, so JSON checks each number; the CBOR
            // writer notes a non-finite one itself.
            let json = syntax == Syntax::Json;
            let finite = std::cell::Cell::new(true);
            let spliced = Spliced::new(syntax, template, &keys, len, |key, k, out| {
                let t = self.times.at(k);
                if key == 0 {
                    let s = self.sample(t);
                    if json {
                        finite.set(finite.get() && finite_sample(&s));
                    }
                    stream::write_item(syntax, out, &s)
                } else {
                    let c = self.camera(t);
                    if json {
                        finite.set(finite.get() && c.as_ref().is_none_or(finite_camera));
                    }
                    stream::write_item(syntax, out, &c)
                }
            });
            let (bytes, written) = spliced.collect_all(len * PATH_SAMPLE_BYTES);
            finite_or_422(finite.get() && !written.non_finite, "g0")?;
            return Ok(negotiate::answer_bytes(syntax, bytes));
        }
        self.check()?;
        let spliced = Spliced::new(syntax, template, &keys, len, move |key, k, out| {
            let t = self.times.at(k);
            match key {
                0 => stream::write_item(syntax, out, &self.sample(t)),
                _ => stream::write_item(syntax, out, &self.camera(t)),
            }
        });
        Ok(negotiate::streamed(syntax, spliced))
    }
}

/// `uncertainty: true`: the covariances of the optimal path, from the noise the matches
/// show; refused where that noise is unknown or the path is a constrained one.
fn uncertainty_of(
    input: &FeatureInput<'_>,
    plan: &FeaturePlan,
    times: &Times,
    deadline: Deadline,
) -> Result<UncertaintyWire, ApiError> {
    let Some(evidence) = plan
        .plane_evidence
        .filter(|e| e.test != PlaneTest::ChiSquareDefault)
    else {
        return Err(ApiError::field(
            "uncertainty",
            "needs the image noise: give `noise_px`, or at least 10 points for the noise \
             the matches show (no `g0`, no `coplanar_tolerance_px`)",
        ));
    };
    if plan.is_constrained() {
        return Err(ApiError::field(
            "uncertainty",
            "is propagated for the optimal path; this one keeps the target in view \
             (constraint active): ask without `keep_in_view`",
        ));
    }
    if times.len().saturating_mul(plan.point_count()) > MAX_UNCERTAIN_POINT_SAMPLES {
        return Err(ApiError::field(
            "uncertainty",
            format!(
                "at most {MAX_UNCERTAIN_POINT_SAMPLES} point-samples with uncertainty: ask for \
                 fewer samples"
            ),
        ));
    }
    let u = uncertainty::propagate(input, plan, times, evidence.noise_px, deadline)?;
    let n = plan.point_count();
    let finite = u.covariances.iter().flatten().all(|v| v.is_finite())
        && u.pose_sigma
            .iter()
            .flatten()
            .flatten()
            .all(|v| v.is_finite());
    finite_or_422(finite, "uncertainty")?;
    Ok(UncertaintyWire {
        noise_px: u.noise_px,
        covariances: u.covariances.chunks(n.max(1)).map(<[_]>::to_vec).collect(),
        camera_sigma: u.pose_sigma,
    })
}

/// With `limits`, the shortest duration under them (docs/MATH.md, "Speed limits"); they
/// exclude `duration_s`.
fn timed_by(
    wire: Option<&SpeedLimitsWire>,
    duration: Option<f64>,
    deadline: Deadline,
    speeds: impl FnMut(f64) -> Speeds,
) -> Result<Option<TimedWire>, ApiError> {
    let Some(wire) = wire else {
        return Ok(None);
    };
    if duration.is_some() {
        return Err(ApiError::field(
            "limits",
            "give either `limits` (the duration is then chosen) or `duration_s`, not both",
        ));
    }
    let limits = SpeedLimits {
        pixel: wire.max_pixel_speed,
        rotation: wire.max_rotation_speed,
        translation: wire.max_translation_speed,
    };
    let timed = speed::shortest_duration(&limits, deadline, speeds)?;
    finite_or_422(timed.duration_s.is_finite(), "limits")?;
    Ok(Some(TimedWire {
        duration_s: timed.duration_s,
        binding: match timed.binding {
            Binding::Pixel => BindingLimit::MaxPixelSpeed,
            Binding::Rotation => BindingLimit::MaxRotationSpeed,
            Binding::Translation => BindingLimit::MaxTranslationSpeed,
        },
        at_t: timed.at_t,
    }))
}

/// A camera pose at t as the answers write it.
fn camera_wire(t: f64, duration: Option<f64>, p: &CameraPose) -> CameraWire {
    CameraWire {
        t,
        time_s: duration.map(|d| t * d),
        rotation: wire_vec(&p.rotation),
        translation: wire_vec(&p.translation),
        centre: wire_vec(&p.centre),
    }
}

/// Plan /collineation-path: validate, plan, and check that every sample is finite.
pub fn collineation_path(
    req: &CollineationPathRequest,
    limits: &Limits,
    deadline: Deadline,
) -> Result<PathAnswer, ApiError> {
    let times = timing(&path_timing(req), limits.max_samples)?;
    let mut duration = features::check_duration(req.duration_s)?;
    let k = intrinsics(req.k.as_ref(), "k")?;
    let g0 = InitialCollineation::new(mat(&req.g0))?;
    let normal = req
        .normal_hint
        .as_ref()
        .map(|v| vec_of(v, "normal_hint"))
        .transpose()?;
    let epipole = req
        .epipole
        .as_ref()
        .map(|v| vec_of(v, "epipole"))
        .transpose()?;
    let hints = SelectionHints {
        normal,
        epipole,
        ..Default::default()
    };
    let path = CollineationPath::plan(
        &g0,
        motion_request(req.motion),
        k.as_ref(),
        &hints,
        tolerance(req.tolerance)?,
    )?;
    finite_or_422(path.scale().is_finite(), "g0")?;
    let timed = timed_by(req.limits.as_ref(), duration, deadline, |t| {
        let camera = path.camera_speeds(t);
        Speeds {
            pixel: None,
            rotation: camera.map(|s| s.0),
            translation: camera.map(|s| s.1),
        }
    })?;
    if let Some(t) = &timed {
        duration = Some(t.duration_s);
    }
    let has_camera = k.is_some() && path.camera_pose(0.0).is_some();
    Ok(PathAnswer {
        head: CollineationPathResponse {
            motion: wire_motion(path.motion()),
            scale: path.scale(),
            rotation_angle: path.rotation_angle(),
            fit_residual: path.fit_residual(),
            decomposition: path.decomposition().map(decomposition_wire),
            samples: Vec::new(),
            camera: has_camera.then(Vec::new),
            limits: timed,
            warnings: path.warnings().iter().map(ToString::to_string).collect(),
        },
        path,
        times,
        duration,
        deadline,
    })
}

/// The request's points as the core's, initial and desired apart (on the stack for up to
/// [`INLINE_POINTS`](crate::geometry::INLINE_POINTS) points).
fn points_of(points: &[PointPair]) -> (PointArray<Vector2<f64>>, PointArray<Vector2<f64>>) {
    let initial = points
        .iter()
        .map(|p| Vector2::new(p.initial.0[0], p.initial.0[1]))
        .collect();
    let desired = points
        .iter()
        .map(|p| Vector2::new(p.desired.0[0], p.desired.0[1]))
        .collect();
    (initial, desired)
}

/// A planned /feature-trajectories answer, before its samples are written: each is
/// computed when it is written, from the plan.
pub struct FeatureAnswer {
    /// The answer with no samples.
    head: FeatureTrajectoriesResponse,
    plan: FeaturePlan,
    times: Times,
    duration: Option<f64>,
    image_size: Option<[f64; 2]>,
    /// `keep_in_view.margin_px`, when asked.
    margin_px: Option<f64>,
    deadline: Deadline,
}

fn visibility_wire(v: &features::Visibility) -> VisibilityWire {
    VisibilityWire {
        inside: v.inside,
        min_margin_px: v.min_margin_px,
        exits: v
            .exits
            .iter()
            .map(|&(point, t)| ExitWire { point, t })
            .collect(),
    }
}

impl FeatureAnswer {
    /// The whole answer, every sample in memory (for small answers, CSV and SVG).
    pub fn response(&self) -> Result<FeatureTrajectoriesResponse, ApiError> {
        let tr = self.plan.trajectories_until(
            &self.times,
            self.duration,
            self.image_size,
            self.deadline,
        )?;
        let mut full = self.head.clone();
        full.visibility = tr.visibility.as_ref().map(visibility_wire);
        full.camera = full
            .camera
            .map(|_| tr.times.iter().filter_map(|&t| self.camera(t)).collect());
        full.samples = FeatureSamples {
            times: tr.times,
            duration_s: self.duration,
            point_count: tr.point_count,
            points: tr.points,
            velocities: tr.velocities,
            depth_ratios: tr.depth_ratios,
        };
        Ok(full)
    }

    pub fn image_size(&self) -> Option<[f64; 2]> {
        self.image_size
    }

    /// The point-samples a picture of it draws.
    pub fn point_samples(&self) -> usize {
        self.times.len().saturating_mul(self.plan.point_count())
    }

    /// The table, whole, or `streamed` sample by sample once every sample has been checked.
    pub fn csv(self, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            return Ok(negotiate::table(render::features_csv(&self.response()?)));
        }
        self.plan
            .check(&self.times, self.duration, self.image_size, self.deadline)?;
        let header = render::features_csv_header(self.duration.is_some());
        let mut buffers = SampleBuffers::with_capacity(self.plan.point_count());
        let rows = Rows::new(header, self.times.len(), move |k, out| {
            let view = view_at(&self.plan, self.duration, self.times.at(k), &mut buffers);
            render::features_csv_rows(out, &view, &self.head.beta, &self.head.inliers);
        });
        Ok(negotiate::streamed_table(rows))
    }

    fn camera(&self, t: f64) -> Option<CameraWire> {
        Some(camera_wire(t, self.duration, &self.plan.camera_pose(t)?))
    }

    /// What the picture adds for `keep_in_view`: the margin and the optimal path under an
    /// active constrained one.
    pub fn overlay(&self) -> Result<render::InViewOverlay, ApiError> {
        let active = self.head.constraint.as_ref().is_some_and(|c| c.active);
        let optimal = if active {
            let tr = self.plan.optimal().trajectories_until(
                &self.times,
                self.duration,
                None,
                self.deadline,
            )?;
            Some(tr.points)
        } else {
            None
        };
        Ok(render::InViewOverlay {
            margin_px: self.margin_px,
            optimal,
        })
    }

    /// The answer in `syntax`: whole, computed once, or `streamed` piece by piece once
    /// every sample has been checked (`FeaturePlan::check`, which also gives the
    /// visibility the answer's head needs).
    pub fn serialized(mut self, syntax: Syntax, streamed: bool) -> Result<Response, ApiError> {
        if !streamed {
            let mut full = self.response()?;
            let n = self.plan.point_count();
            let expected = self.times.len() * (n * FEATURE_SAMPLE_BYTES + FEATURE_CAMERA_BYTES);
            if syntax == Syntax::Json {
                let mut bytes = Vec::with_capacity(2048 + expected);
                stream::write_json(&mut bytes, &full);
                return Ok(negotiate::answer_bytes(syntax, bytes));
            }
            // CBOR: the samples and poses spliced into the rest, each by `api/cbor.rs`.
            let samples = std::mem::take(&mut full.samples);
            let camera = full.camera.as_mut().map(std::mem::take);
            let mut template = Vec::with_capacity(2048);
            let head = stream::write(syntax, &mut template, &full);
            let spliced = Spliced::new(
                syntax,
                template,
                &["samples", "camera"],
                samples.times.len(),
                |key, k, out| match (key, &camera) {
                    (1, Some(c)) => stream::write_item(syntax, out, &c[k]),
                    _ => stream::write_item(syntax, out, &samples.view(k)),
                },
            );
            let (bytes, written) = spliced.collect_all(expected);
            finite_or_422(!head.and(written).non_finite, "points")?;
            return Ok(negotiate::answer_bytes(syntax, bytes));
        }
        let visibility =
            self.plan
                .check(&self.times, self.duration, self.image_size, self.deadline)?;
        self.head.visibility = visibility.as_ref().map(visibility_wire);
        let mut template = Vec::with_capacity(1024);
        let head = stream::write(syntax, &mut template, &self.head);
        finite_or_422(!head.non_finite, "points")?;
        let mut buffers = SampleBuffers::with_capacity(self.plan.point_count());
        let len = self.times.len();
        let keys = ["samples", "camera"];
        let spliced = Spliced::new(syntax, template, &keys, len, move |key, k, out| {
            let t = self.times.at(k);
            if key == 1 {
                return stream::write_item(syntax, out, &self.camera(t));
            }
            let view = view_at(&self.plan, self.duration, t, &mut buffers);
            stream::write_item(syntax, out, &view)
        });
        Ok(negotiate::streamed(syntax, spliced))
    }
}

/// The sample at `t` of `plan`, computed into `buffers` as a streamed answer writes it:
/// the same computation as the check's before the answer began, so it succeeds again.
fn view_at<'b>(
    plan: &FeaturePlan,
    duration: Option<f64>,
    t: f64,
    buffers: &'b mut SampleBuffers,
) -> SampleView<'b> {
    buffers.clear();
    let _ = plan.sample_at(t, duration.map_or(1.0, |d| 1.0 / d), buffers);
    SampleView {
        t,
        time_s: duration.map(|d| t * d),
        points: &buffers.points,
        velocities: &buffers.velocities,
        depth_ratios: &buffers.depth_ratios,
    }
}

/// Plan /feature-trajectories: validate, plan, and check every sample.
pub fn feature_trajectories(
    req: &FeatureTrajectoriesRequest,
    limits: &Limits,
    deadline: Deadline,
) -> Result<FeatureAnswer, ApiError> {
    let times = timing(&feature_timing(req), limits.max_samples)?;
    let max_output = limits.max_output;
    if times.len().saturating_mul(req.points.len()) > max_output {
        return Err(ApiError::field(
            "samples",
            format!(
                "samples × points = {} × {} exceeds the output limit of {max_output}: ask for fewer samples",
                times.len(),
                req.points.len()
            ),
        ));
    }
    let mut duration = features::check_duration(req.duration_s)?;
    let k = intrinsics(req.k.as_ref(), "k")?;
    let image_size = req
        .image_size
        .map(|s| features::check_image_size(s.0))
        .transpose()?;
    let (initial, desired) = points_of(&req.points);
    let input = FeatureInput {
        initial: &initial,
        desired: &desired,
        g0: req.g0.as_ref().map(mat),
        epipole: req
            .epipole
            .as_ref()
            .map(|e| vec_of(e, "epipole"))
            .transpose()?,
        k: k.as_ref(),
        motion: motion_request(req.motion),
        normal_hint: req
            .normal_hint
            .as_ref()
            .map(|v| vec_of(v, "normal_hint"))
            .transpose()?,
        tolerance: tolerance(req.tolerance)?,
        plane_points: req.plane_points.map(|p| p.0),
        robust: req.robust.map(|r| {
            r.threshold_px
                .map_or(InlierThreshold::FromNoise, InlierThreshold::Pixels)
        }),
        coplanar_tolerance_px: req.coplanar_tolerance_px,
        noise_px: req.noise_px,
        held_inliers: None,
        deadline,
    };
    // What keep_in_view needs is said before anything else can fail for its lack.
    let keep = match (req.keep_in_view, image_size, k.as_ref()) {
        (None, _, _) => None,
        (Some(keep), Some(size), Some(k)) => Some((keep, size, k)),
        (Some(_), size, _) => {
            let missing = if size.is_none() { "image_size" } else { "k" };
            return Err(ApiError::field(
                "keep_in_view",
                format!("keeping the target in view needs `{missing}`: give it"),
            ));
        }
    };
    let mut plan = features::plan(&input)?;
    let constraint = match keep {
        None => None,
        Some((keep, size, k)) => {
            let found = plan.keep_in_view(k, size, keep.margin_px, deadline)?;
            Some(ConstraintWire {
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
    let mut buffers = SampleBuffers::with_capacity(plan.point_count());
    let timed = timed_by(req.limits.as_ref(), duration, deadline, |t| {
        plan.speeds(t, &mut buffers)
    })?;
    if let Some(t) = &timed {
        duration = Some(t.duration_s);
    }
    let finite = plan
        .beta
        .iter()
        .chain(&plan.residual_px)
        .all(|v| v.is_finite())
        && plan.epipole.is_none_or(|e| e.iter().all(|v| v.is_finite()));
    // G0 comes from the request when given, else from the points.
    let source = if req.g0.is_some() { "g0" } else { "points" };
    finite_or_422(finite && plan.path.scale().is_finite(), source)?;
    let head = FeatureTrajectoriesResponse {
        motion: wire_motion(plan.path.motion()),
        g0: wire_mat(plan.path.initial()),
        g0_source: match plan.g0_source {
            features::Source::Given => G0Source::Given,
            _ => G0Source::Estimated,
        },
        plane: match plan.plane {
            features::Plane::Given => PlaneKind::Given,
            features::Plane::Coplanar => PlaneKind::Coplanar,
            features::Plane::Virtual(_) => PlaneKind::Virtual,
        },
        plane_points: match plan.plane {
            features::Plane::Virtual(p) => Some(Triple(p)),
            _ => None,
        },
        plane_evidence: plan.plane_evidence.map(|e| PlaneEvidenceWire {
            test: match e.test {
                PlaneTest::Fisher => PlaneTestWire::Fisher,
                PlaneTest::ChiSquareGiven => PlaneTestWire::ChiSquare,
                PlaneTest::ChiSquareDefault => PlaneTestWire::ChiSquareDefault,
            },
            noise_px: e.noise_px,
            homography_rms_px: e.homography_rms_px,
            fundamental_rms_px: e.fundamental_rms_px,
            statistic: e.statistic,
            critical: e.critical,
            coplanar: e.coplanar,
        }),
        robust: plan.robust.map(|r| RobustWire {
            threshold_px: r.threshold_px,
            noise_px: r.noise_px,
            duplicates_merged: r.merged,
        }),
        scale: plan.path.scale(),
        epipole: plan.epipole.as_ref().map(wire_vec),
        epipole_source: plan.epipole_source.map(|s| match s {
            features::Source::Given => EpipoleSource::Given,
            features::Source::Estimated => EpipoleSource::Estimated,
            features::Source::Decomposition => EpipoleSource::Decomposition,
        }),
        // β stays in the plan too, which samples with it; the rest is moved.
        beta: plan.beta.clone(),
        residual_px: std::mem::take(&mut plan.residual_px),
        inliers: std::mem::take(&mut plan.inliers),
        // Known once the samples are: `FeatureAnswer::serialized`.
        visibility: None,
        samples: FeatureSamples {
            times: Vec::new(),
            duration_s: duration,
            point_count: plan.point_count(),
            points: Vec::new(),
            velocities: Vec::new(),
            depth_ratios: Vec::new(),
        },
        camera: plan.camera_pose(0.0).map(|_| Vec::new()),
        constraint,
        limits: timed,
        uncertainty,
        decomposition: plan.path.decomposition().map(decomposition_wire),
        warnings: plan
            .warnings
            .iter()
            .chain(plan.path.warnings())
            .map(ToString::to_string)
            .collect(),
    };
    Ok(FeatureAnswer {
        head,
        plan,
        times,
        duration,
        image_size,
        margin_px: req.keep_in_view.map(|k| k.margin_px),
        deadline,
    })
}

/// Plan /validate.
pub fn validate(
    req: &ValidateRequest,
    limits: &Limits,
    deadline: Deadline,
) -> Result<ValidateResponse, ApiError> {
    let times = timing(&validate_timing(req), limits.max_samples)?;
    let k_hat = Intrinsics::new(mat(&req.k_hat), "k_hat")?;
    let references = match &req.references {
        Some(list) if list.len() > limits.max_references => {
            return Err(ApiError::field(
                "references",
                format!(
                    "at most {} reference calibrations per request, got {}",
                    limits.max_references,
                    list.len()
                ),
            ))
        }
        Some(list) => list
            .iter()
            .enumerate()
            .map(|(i, m)| Intrinsics::new(mat(m), &format!("references[{i}]")))
            .collect::<Result<Vec<_>, _>>()?,
        None => sensitivity::default_references(&k_hat)?,
    };
    let tol = tolerance(req.tolerance)?;
    let motion = motion_request(req.motion);
    let normal_hint = req
        .normal_hint
        .as_ref()
        .map(|v| vec_of(v, "normal_hint"))
        .transpose()?;
    let (initial, desired) = req.points.as_deref().map(points_of).unwrap_or_default();
    let probe = match (&req.g0, &req.points) {
        (None, None) => return Err(ApiError::field("g0", "give `g0`, `points`, or both")),
        (Some(g), None) => Probe::Collineation(mat(g)),
        // With points, they are the probe; a given G0 is the one they are planned with.
        (g0, Some(p)) => {
            if times.len().saturating_mul(p.len()) > limits.max_output {
                return Err(ApiError::field(
                    "samples",
                    format!(
                        "samples × points exceeds the output limit of {}",
                        limits.max_output
                    ),
                ));
            }
            Probe::Points(Box::new(FeatureInput {
                initial: &initial,
                desired: &desired,
                g0: g0.as_ref().map(mat),
                epipole: None,
                k: None,
                motion,
                normal_hint,
                tolerance: tol,
                plane_points: None,
                robust: None,
                coplanar_tolerance_px: None,
                noise_px: None,
                held_inliers: None,
                deadline,
            }))
        }
    };
    let comparison = sensitivity::Comparison {
        motion,
        tolerance: tol,
        times: &times,
        tolerance_px: req.tolerance_px.unwrap_or(1e-3),
        normal_hint,
        deadline,
    };
    let report = sensitivity::validate(&probe, &k_hat, &references, &comparison)?;
    Ok(ValidateResponse {
        motion: wire_motion(report.motion),
        invariant: report.invariant,
        max_deviation_px: report.max_deviation_px,
        max_deviation_g: report.max_deviation_g,
        probe: match report.probe {
            sensitivity::Probed::Points => ProbeKind::Points,
            sensitivity::Probed::Grid => ProbeKind::Grid,
        },
        cases: report
            .cases
            .iter()
            .map(|c| ValidateCase {
                k: wire_mat(&c.k),
                max_deviation_px: c.max_deviation_px,
                max_deviation_g: c.max_deviation_g,
                at_t: c.at_t,
                error: c.error.clone(),
            })
            .collect(),
        checks: report
            .checks
            .iter()
            .map(|c| ValidateCheck {
                name: c.name.to_string(),
                ok: c.ok,
                detail: c.detail.clone(),
            })
            .collect(),
    })
}

pub(crate) fn path_timing(req: &CollineationPathRequest) -> Timing<'_> {
    Timing {
        samples: req.samples,
        times: req.times.as_deref(),
        times_s: req.times_s.as_deref(),
        duration_s: req.duration_s,
    }
}

pub(crate) fn feature_timing(req: &FeatureTrajectoriesRequest) -> Timing<'_> {
    Timing {
        samples: req.samples,
        times: req.times.as_deref(),
        times_s: req.times_s.as_deref(),
        duration_s: req.duration_s,
    }
}

fn validate_timing(req: &ValidateRequest) -> Timing<'_> {
    Timing {
        samples: req.samples,
        times: req.times.as_deref(),
        times_s: None,
        duration_s: None,
    }
}

/// The work of a /validate request: every sample of every probe point, planned once with
/// K̂ and once with each reference (25 grid points probe a `g0`).
fn validate_work(req: &ValidateRequest) -> usize {
    let references = req.references.as_ref().map_or(4, Vec::len);
    validate_timing(req)
        .count()
        .saturating_mul(req.points.as_ref().map_or(25, Vec::len))
        .saturating_mul(references.saturating_add(1))
}

/// Run `f` inline when it is small, on the blocking pool when it is `large`, so that a
/// long computation never holds up the async workers (and with them `/healthz`). `f`
/// stops by itself at the request's deadline ([`Deadline`]); `ticket`, its admission,
/// goes with it and is given back when it ends, even after the timeout has answered.
async fn compute<T: Send + 'static>(
    large: bool,
    ticket: Ticket,
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    if !large {
        return f();
    }
    let work = move || {
        let result = f();
        drop(ticket);
        result
    };
    match tokio::task::spawn_blocking(work).await {
        Ok(result) => result,
        Err(e) if e.is_panic() => {
            tracing::error!("a request panicked on the blocking pool: {e}");
            Err(bare_status(StatusCode::INTERNAL_SERVER_ERROR))
        }
        // Cancelled: the runtime is shutting down.
        Err(_) => Err(ApiError::overloaded(1)),
    }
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
    let limits = state.limits;
    let large = path_timing(&req).count().saturating_mul(PATH_SAMPLE_BYTES) > LARGE_ANSWER_BYTES;
    ticket.reserve(cost::path(&req, repr, large), "samples")?;
    compute(large, ticket, move || {
        let answer = collineation_path(&req, &limits, deadline)?;
        negotiate::render_path(repr, answer, large)
    })
    .await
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
    let limits = state.limits;
    // keep_in_view, robust and uncertainty are long whatever the answer's size.
    let heavy = req.keep_in_view.is_some() || req.robust.is_some() || req.uncertainty;
    let large = feature_timing(&req)
        .count()
        .saturating_mul(req.points.len())
        .saturating_mul(FEATURE_SAMPLE_BYTES)
        > LARGE_ANSWER_BYTES;
    let (bytes, field) = cost::features(&req, repr, large);
    ticket.reserve(bytes, field)?;
    compute(large || heavy, ticket, move || {
        let answer = feature_trajectories(&req, &limits, deadline)?;
        negotiate::render_features(repr, answer, large)
    })
    .await
}

/// Measure how the plan depends on the calibration K̂.
#[utoipa::path(
    post,
    path = "/validate",
    tag = "planning",
    request_body(content((ValidateRequest = "application/json"), (ValidateRequest = "application/cbor"))),
    responses(
        (status = 200, description = "Deviations per reference calibration and checks, in JSON or CBOR",
            content((ValidateResponse = "application/json"), (ValidateResponse = "application/cbor"))),
        (status = 422, description = "Invalid or degenerate input", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    )
)]
pub async fn post_validate(
    State(state): State<Arc<AppState>>,
    Admitted(mut ticket): Admitted,
    RequestDeadline(deadline): RequestDeadline,
    accept: Accept,
    ApiBody(req): ApiBody<ValidateRequest>,
) -> Result<Response, ApiError> {
    let syntax = negotiate::choose_data(&accept)?;
    let limits = state.limits;
    ticket.reserve(cost::validate(&req), "references")?;
    compute(validate_work(&req) > LARGE_VALIDATION, ticket, move || {
        negotiate::whole(syntax, &validate(&req, &limits, deadline)?, "k_hat")
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::admission::Admission;
    use std::time::{Duration, Instant};

    #[tokio::test]
    async fn large_work_that_panics_is_a_500() {
        let ticket = Admission::new(1, 1 << 20).admit().unwrap();
        let panicked = compute(true, ticket, || -> Result<(), ApiError> {
            panic!("a bug in the core")
        })
        .await;
        assert_eq!(
            panicked.unwrap_err().status,
            StatusCode::INTERNAL_SERVER_ERROR
        );
    }

    #[tokio::test]
    async fn the_admission_is_held_until_the_work_ends_not_until_the_answer() {
        let admission = Admission::new(1, 1 << 20);
        let (release, wait) = std::sync::mpsc::channel::<()>();
        let work = compute(true, admission.admit().unwrap(), move || {
            let _ = wait.recv();
            Ok(())
        });
        // The answer is given up, as the timeout layer gives it up.
        let given_up = tokio::time::timeout(Duration::from_millis(50), work).await;
        assert!(given_up.is_err());
        assert_eq!(
            admission.admit().unwrap_err().status,
            503,
            "the work goes on"
        );
        release.send(()).unwrap();
        for _ in 0..200 {
            if admission.admit().is_ok() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        panic!("the permit was not given back when the work ended");
    }

    fn timed<'a>(
        samples: Option<u64>,
        times: Option<&'a [f64]>,
        times_s: Option<&'a [f64]>,
    ) -> Timing<'a> {
        Timing {
            samples,
            times,
            times_s,
            duration_s: Some(10.0),
        }
    }

    #[test]
    fn the_work_of_a_request_counts_its_times_else_its_samples() {
        assert_eq!(timed(None, Some(&[0.0; 600]), None).count(), 600);
        assert_eq!(timed(None, None, Some(&[0.0; 30])).count(), 30);
        assert_eq!(
            timed(Some(7), Some(&[0.5]), None).count(),
            1,
            "times decide"
        );
        assert_eq!(timed(Some(7), None, None).count(), 7);
        assert_eq!(timed(None, None, None).count(), DEFAULT_SAMPLES as usize);
    }

    #[test]
    fn times_in_seconds_are_scaled_by_the_duration() {
        let times = timing(&timed(None, None, Some(&[0.0, 5.0, 10.0])), 100).unwrap();
        assert_eq!(times.iter().collect::<Vec<_>>(), [0.0, 0.5, 1.0]);
        let e = timing(&timed(None, None, Some(&[10.5])), 100).unwrap_err();
        assert_eq!(e.errors[0].field, "times_s[0]");
        let e = timing(&timed(Some(3), None, Some(&[1.0])), 100).unwrap_err();
        assert_eq!(e.errors[0].field, "times_s");
        let mut no_duration = timed(None, None, Some(&[1.0]));
        no_duration.duration_s = None;
        let e = timing(&no_duration, 100).unwrap_err();
        assert_eq!(e.errors[0].field, "times_s");
    }

    fn k_hat() -> Matrix3 {
        Matrix3([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    }

    /// A /validate request of 11 samples with `references` copies of K̂ (none: the
    /// default ones).
    fn validation(g0: Option<Matrix3>, references: Option<usize>) -> ValidateRequest {
        ValidateRequest {
            g0,
            points: None,
            k_hat: k_hat(),
            references: references.map(|n| vec![k_hat(); n]),
            motion: MotionRequest::Auto,
            samples: Some(11),
            times: None,
            tolerance_px: None,
            tolerance: None,
            normal_hint: None,
        }
    }

    #[test]
    fn the_work_of_a_validation_counts_its_references() {
        assert_eq!(validate_work(&validation(None, None)), 11 * 25 * 5);
        assert_eq!(
            validate_work(&validation(None, Some(19_000))),
            11 * 25 * 19_001
        );
    }

    #[test]
    fn a_validation_stops_at_its_deadline() {
        let limits = Limits {
            max_body_bytes: 1 << 20,
            body_budget_bytes: 1 << 20,
            max_samples: 10_000,
            max_output: 1_000_000,
            max_references: 1_000_000,
            request_timeout: Duration::from_secs(10),
            concurrency_limit: 1,
            work_budget_bytes: 1 << 20,
        };
        let g0 = Matrix3([
            [0.4603, 0.4145, -597.3284],
            [-0.2476, 0.6107, -376.0835],
            [-0.0001, 0.0006, -1.5281],
        ]);
        let req = validation(Some(g0), Some(100_000));
        let start = Instant::now();
        let e = validate(
            &req,
            &limits,
            Deadline::at(start + Duration::from_millis(50)),
        )
        .unwrap_err();
        assert_eq!(e.status, StatusCode::SERVICE_UNAVAILABLE);
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            start.elapsed()
        );
    }
}

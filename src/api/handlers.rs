//! The three endpoints: translate wire types into core calls and core results into
//! wire types. No geometry here.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use nalgebra::Vector2;

use super::errors::{bare_status, ApiError, ApiJson};
use super::negotiate::{self, Accept};
use super::types::*;
use crate::geometry::decomposition::Decomposition;
use crate::geometry::features::{self, FeatureInput, DEFAULT_COPLANAR_TOLERANCE_PX};
use crate::geometry::sensitivity::{self, Probe};
use crate::geometry::{
    self as core, CollineationPath, InitialCollineation, Intrinsics, Mat3, PointArray,
    SelectionHints, Times, Vec3,
};
use crate::server::{Budget, Current};

/// Default relative tolerance of `motion = auto`.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;
/// Default number of samples.
pub const DEFAULT_SAMPLES: u64 = 11;
/// Work (samples × points) above which a request is computed off the async workers.
const BLOCKING_WORK: usize = 20_000;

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

/// Timing: `samples` or `times`, within the sample limit.
pub(crate) fn timing(
    samples: Option<u64>,
    times: Option<Vec<f64>>,
    max_samples: usize,
) -> Result<Times, ApiError> {
    match (samples, times) {
        (Some(_), Some(_)) => Err(ApiError::field(
            "times",
            "give either `samples` or `times`, not both",
        )),
        (_, Some(times)) => {
            if times.len() > max_samples {
                return Err(ApiError::field(
                    "times",
                    format!("at most {max_samples} times per request"),
                ));
            }
            Ok(Times::from_list(times)?)
        }
        (samples, None) => {
            let n = samples.unwrap_or(DEFAULT_SAMPLES);
            if n > max_samples as u64 {
                return Err(ApiError::field(
                    "samples",
                    format!("at most {max_samples} samples per request, got {n}"),
                ));
            }
            Ok(Times::evenly(n as usize)?)
        }
    }
}

fn intrinsics(k: Option<&Matrix3>, field: &str) -> Result<Option<Intrinsics>, ApiError> {
    k.map(|k| Intrinsics::new(mat(k), field))
        .transpose()
        .map_err(ApiError::from)
}

fn tolerance(t: Option<f64>) -> Result<f64, ApiError> {
    Ok(core::collineation::check_tolerance(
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
        reason: d.reason.as_str().into(),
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

/// Plan /collineation-path (core call and translation), shared with the renderers.
pub fn collineation_path(
    req: &CollineationPathRequest,
    max_samples: usize,
) -> Result<CollineationPathResponse, ApiError> {
    let times = timing(req.samples, req.times.clone(), max_samples)?;
    let duration = features::check_duration(req.duration_s)?;
    let k = intrinsics(req.k.as_ref(), "k")?;
    let g0 = InitialCollineation::new(mat(&req.g0))?;
    let normal = req
        .normal_hint
        .as_ref()
        .map(|v| vec_of(v, "normal_hint"))
        .transpose()?;
    let hints = SelectionHints {
        normal,
        ..Default::default()
    };
    let path = CollineationPath::plan(
        &g0,
        motion_request(req.motion),
        k.as_ref(),
        &hints,
        tolerance(req.tolerance)?,
    )?;
    let per = duration.map_or(1.0, |d| 1.0 / d);
    let mut samples = Vec::with_capacity(times.len());
    let mut camera = k.map(|_| Vec::with_capacity(times.len()));
    let mut finite = true;
    for t in times.iter() {
        let s = path.sample(t);
        let g_dot = s.g_dot * per;
        finite &= core::all_finite(&s.g) && core::all_finite(&g_dot);
        let time_s = duration.map(|d| t * d);
        samples.push(PathSampleWire {
            t,
            time_s,
            q: s.q,
            g: wire_mat(&s.g),
            g_dot: wire_mat(&g_dot),
        });
        if let (Some(cam), Some(p)) = (camera.as_mut(), path.camera_pose(t)) {
            finite &= [p.rotation, p.translation, p.centre]
                .iter()
                .all(|v| v.iter().all(|x| x.is_finite()));
            cam.push(CameraWire {
                t,
                time_s,
                rotation: wire_vec(&p.rotation),
                translation: wire_vec(&p.translation),
                centre: wire_vec(&p.centre),
            });
        }
    }
    finite_or_422(finite && path.scale().is_finite(), "g0")?;
    Ok(CollineationPathResponse {
        motion: wire_motion(path.motion()),
        scale: path.scale(),
        rotation_angle: path.rotation_angle(),
        fit_residual: path.fit_residual(),
        decomposition: path.decomposition().map(decomposition_wire),
        samples,
        camera: camera.filter(|c| !c.is_empty()),
        warnings: path.warnings().to_vec(),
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

/// Plan /feature-trajectories.
pub fn feature_trajectories(
    req: &FeatureTrajectoriesRequest,
    max_samples: usize,
    max_output: usize,
) -> Result<FeatureTrajectoriesResponse, ApiError> {
    let times = timing(req.samples, req.times.clone(), max_samples)?;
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
    let duration = features::check_duration(req.duration_s)?;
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
        robust_threshold_px: req.robust.map(|r| r.threshold_px),
        coplanar_tolerance_px: req
            .coplanar_tolerance_px
            .unwrap_or(DEFAULT_COPLANAR_TOLERANCE_PX),
    };
    let mut plan = features::plan(&input)?;
    let tr = plan.trajectories(&times, duration, image_size)?;
    let finite = plan
        .beta
        .iter()
        .chain(&plan.residual_px)
        .all(|v| v.is_finite())
        && plan.epipole.is_none_or(|e| e.iter().all(|v| v.is_finite()));
    // G0 comes from the request when given, else from the points.
    let source = if req.g0.is_some() { "g0" } else { "points" };
    finite_or_422(finite && plan.path.scale().is_finite(), source)?;
    Ok(FeatureTrajectoriesResponse {
        motion: wire_motion(plan.path.motion()),
        g0: wire_mat(plan.path.initial()),
        g0_source: plan.g0_source.as_str(),
        plane: plan.plane.as_str(),
        plane_points: match plan.plane {
            features::Plane::Virtual(p) => Some(Triple(p)),
            _ => None,
        },
        scale: plan.path.scale(),
        epipole: plan.epipole.as_ref().map(wire_vec),
        epipole_source: plan.epipole_source.map(|s| s.as_str()),
        // Moved, not copied: the plan is not used after this.
        beta: std::mem::take(&mut plan.beta),
        residual_px: std::mem::take(&mut plan.residual_px),
        inliers: std::mem::take(&mut plan.inliers),
        visibility: tr.visibility.as_ref().map(|v| VisibilityWire {
            inside: v.inside,
            min_margin_px: v.min_margin_px,
            exits: v
                .exits
                .iter()
                .map(|&(point, t)| ExitWire { point, t })
                .collect(),
        }),
        samples: FeatureSamples {
            times: tr.times,
            duration_s: duration,
            point_count: tr.point_count,
            points: tr.points,
            velocities: tr.velocities,
        },
        decomposition: plan.path.decomposition().map(decomposition_wire),
        warnings: plan.path.warnings().to_vec(),
    })
}

/// Plan /validate.
pub fn validate(
    req: &ValidateRequest,
    max_samples: usize,
    max_output: usize,
) -> Result<ValidateResponse, ApiError> {
    let times = timing(req.samples, req.times.clone(), max_samples)?;
    let k_hat = Intrinsics::new(mat(&req.k_hat), "k_hat")?;
    let references = match &req.references {
        Some(list) => list
            .iter()
            .enumerate()
            .map(|(i, m)| Intrinsics::new(mat(m), &format!("references[{i}]")))
            .collect::<Result<Vec<_>, _>>()?,
        None => sensitivity::default_references(&k_hat)?,
    };
    let tol = tolerance(req.tolerance)?;
    let motion = motion_request(req.motion);
    let (initial, desired) = req.points.as_deref().map(points_of).unwrap_or_default();
    let probe = match (&req.g0, &req.points) {
        (Some(_), Some(_)) => {
            return Err(ApiError::field(
                "points",
                "give either `g0` or `points`, not both",
            ))
        }
        (None, None) => return Err(ApiError::field("g0", "give `g0` or `points`")),
        (Some(g), None) => Probe::Collineation(mat(g)),
        (None, Some(p)) => {
            if times.len().saturating_mul(p.len()) > max_output {
                return Err(ApiError::field(
                    "samples",
                    format!("samples × points exceeds the output limit of {max_output}"),
                ));
            }
            Probe::Points(FeatureInput {
                initial: &initial,
                desired: &desired,
                g0: None,
                epipole: None,
                k: None,
                motion,
                normal_hint: None,
                tolerance: tol,
                plane_points: None,
                robust_threshold_px: None,
                coplanar_tolerance_px: DEFAULT_COPLANAR_TOLERANCE_PX,
            })
        }
    };
    let report = sensitivity::validate(
        &probe,
        &k_hat,
        &references,
        motion,
        tol,
        &times,
        req.tolerance_px.unwrap_or(1e-3),
    )?;
    Ok(ValidateResponse {
        motion: wire_motion(report.motion),
        invariant: report.invariant,
        max_deviation_px: report.max_deviation_px,
        max_deviation_g: report.max_deviation_g,
        probe: report.probe.to_string(),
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

/// How many samples a request asks for, before validation (for [`compute`]'s choice): its
/// `times`, else its `samples`, else the default.
fn sample_count(samples: Option<u64>, times: Option<&[f64]>) -> usize {
    times.map_or_else(
        || usize::try_from(samples.unwrap_or(DEFAULT_SAMPLES)).unwrap_or(usize::MAX),
        <[f64]>::len,
    )
}

/// Run `f` inline when it is small, on the blocking pool when it is large.
///
/// `f` plans and renders: a large response takes as long to write as to compute (a
/// 40 MB /feature-trajectories answer, about 100 ms), and written on the worker it would
/// hold up every other connection of that worker as long. Large work first waits for its
/// share of the server's work budget (`server/budget.rs`), and keeps it until its answer
/// is sent, which bounds the memory the large answers hold at once.
async fn compute(
    current: Current,
    work: usize,
    f: impl FnOnce() -> Result<Response, ApiError> + Send + 'static,
) -> Result<Response, ApiError> {
    if work <= BLOCKING_WORK {
        return f();
    }
    let budget = current.with(|state| state.large_work.clone())?;
    let permit = budget
        .reserve(work)
        .await
        .map_err(|_| ApiError::overloaded(1))?;
    // A panic in `f` is a 500, as one on the worker is (`server/observe.rs`); a task the
    // runtime cancelled (shutting down) is a 503.
    let response = tokio::task::spawn_blocking(f).await.unwrap_or_else(|e| {
        Err(if e.is_panic() {
            bare_status(StatusCode::INTERNAL_SERVER_ERROR)
        } else {
            ApiError::overloaded(1)
        })
    })?;
    Ok(Budget::hold(response, permit))
}

/// Plan the optimal collineation path G(t) for an initial collineation G0.
#[utoipa::path(
    post,
    path = "/collineation-path",
    tag = "planning",
    request_body = CollineationPathRequest,
    responses(
        (status = 200, description = "The path G(t), sampled: JSON, or with `Accept` an SVG of the camera \
            trajectory in F* (needs `k`) or a CSV with one row per sample",
            content((CollineationPathResponse = "application/json"), (String = "image/svg+xml"), (String = "text/csv"))),
        (status = 422, description = "Invalid or degenerate input", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    ),
    security((), ("bearer" = []))
)]
pub async fn post_collineation_path(
    State(current): State<Current>,
    accept: Accept,
    ApiJson(req): ApiJson<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    let repr = negotiate::choose(&accept, req.k.is_some())?;
    let max = current.limits()?.max_samples;
    let work = sample_count(req.samples, req.times.as_deref());
    compute(current, work, move || {
        negotiate::render_path(repr, &collineation_path(&req, max)?)
    })
    .await
}

/// Plan the image trajectories s*(t) of matched points.
#[utoipa::path(
    post,
    path = "/feature-trajectories",
    tag = "planning",
    request_body = FeatureTrajectoriesRequest,
    responses(
        (status = 200, description = "Trajectories, velocities, β: JSON, or with `Accept` an SVG of the image \
            plane or a CSV with one row per sample and point",
            content((FeatureTrajectoriesResponse = "application/json"), (String = "image/svg+xml"), (String = "text/csv"))),
        (status = 422, description = "Invalid or degenerate input, or output over the limit", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    ),
    security((), ("bearer" = []))
)]
pub async fn post_feature_trajectories(
    State(current): State<Current>,
    accept: Accept,
    ApiJson(req): ApiJson<FeatureTrajectoriesRequest>,
) -> Result<Response, ApiError> {
    let repr = negotiate::choose(&accept, true)?;
    let limits = current.limits()?;
    let (max_s, max_o) = (limits.max_samples, limits.max_output);
    let work = sample_count(req.samples, req.times.as_deref()).saturating_mul(req.points.len());
    let image_size = req.image_size.map(|s| s.0);
    compute(current, work, move || {
        negotiate::render_features(repr, &feature_trajectories(&req, max_s, max_o)?, image_size)
    })
    .await
}

/// Measure how the plan depends on the calibration K̂.
#[utoipa::path(
    post,
    path = "/validate",
    tag = "planning",
    request_body = ValidateRequest,
    responses(
        (status = 200, description = "Deviations per reference calibration and checks", body = ValidateResponse),
        (status = 422, description = "Invalid or degenerate input", body = Problem, content_type = "application/problem+json"),
        PlanningProblems,
    ),
    security((), ("bearer" = []))
)]
pub async fn post_validate(
    State(current): State<Current>,
    accept: Accept,
    ApiJson(req): ApiJson<ValidateRequest>,
) -> Result<Response, ApiError> {
    negotiate::choose_json_only(&accept)?;
    let limits = current.limits()?;
    let (max_s, max_o) = (limits.max_samples, limits.max_output);
    let work = sample_count(req.samples, req.times.as_deref())
        .saturating_mul(req.points.as_ref().map_or(25, |p| p.len()))
        .saturating_mul(5);
    compute(current, work, move || {
        Ok(negotiate::json(&validate(&req, max_s, max_o)?))
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::{run_in, AppState, Limits};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    #[tokio::test]
    async fn large_work_that_panics_is_a_500_and_gives_its_budget_back() {
        let state = Arc::new(AppState {
            limits: Limits {
                max_body_bytes: 1,
                max_samples: 2,
                max_output: 1,
            },
            metrics: Arc::new(crate::server::metrics::Metrics::new()),
            ready: AtomicBool::new(true),
            large_work: Budget::new(BLOCKING_WORK * 2),
            large_bodies: Budget::new(1),
        });
        let large = BLOCKING_WORK * 2;
        let panicked = run_in(
            state.clone(),
            compute(Current, large, || -> Result<Response, ApiError> {
                panic!("a bug in the core")
            }),
        )
        .await;
        assert_eq!(
            panicked.map(|_| ()).unwrap_err().status,
            StatusCode::INTERNAL_SERVER_ERROR
        );
        // The whole budget is free again: another large request runs.
        let ok = tokio::time::timeout(
            std::time::Duration::from_secs(5),
            run_in(
                state,
                compute(Current, large, || Ok(Response::new("done".into()))),
            ),
        )
        .await
        .expect("the budget was given back");
        assert_eq!(ok.unwrap().status(), StatusCode::OK);
    }

    #[test]
    fn the_work_of_a_request_counts_its_times_else_its_samples() {
        assert_eq!(sample_count(None, Some(&[0.0; 600])), 600);
        assert_eq!(sample_count(Some(7), Some(&[0.5])), 1, "times decide");
        assert_eq!(sample_count(Some(7), None), 7);
        assert_eq!(sample_count(None, None), DEFAULT_SAMPLES as usize);
    }
}

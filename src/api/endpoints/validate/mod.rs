//! POST /validate: how the plan depends on the calibration K̂.

pub mod types;

use std::sync::Arc;

use axum::extract::State;
use axum::response::Response;

use crate::api::answer::{compute, whole};
use crate::api::cost;
use crate::api::errors::ApiError;
use crate::api::extract::{Admitted, ApiBody, RequestDeadline};
use crate::api::negotiate::{self, Accept};
use crate::api::state::AppState;
use crate::api::wire::{points_of, Matrix3, PlanningProblems, Problem};
use crate::geometry::sensitivity::{self, Probed, Report, ValidateRequest as Validation};
use crate::geometry::times::Timing;
use types::*;

/// Work (samples × probe points × calibrations planned) computed off the async workers
/// beyond this.
const LARGE_VALIDATION: usize = 20_000;

impl From<ValidateRequest> for Validation {
    fn from(req: ValidateRequest) -> Self {
        Self {
            k_hat: req.k_hat.core(),
            references: req
                .references
                .map(|list| list.iter().map(Matrix3::core).collect()),
            motion: req.motion.into(),
            tolerance: req.tolerance,
            normal_hint: req.normal_hint.map(|v| v.0),
            g0: req.g0.as_ref().map(Matrix3::core),
            points: req.points.as_deref().map(points_of),
            timing: Timing {
                samples: req.samples,
                times: req.times,
                times_s: None,
                duration_s: None,
            },
            tolerance_px: req.tolerance_px,
        }
    }
}

impl From<Report> for ValidateResponse {
    fn from(report: Report) -> Self {
        Self {
            motion: report.motion.into(),
            invariant: report.invariant,
            max_deviation_px: report.max_deviation_px,
            max_deviation_g: report.max_deviation_g,
            probe: match report.probe {
                Probed::Points => ProbeKind::Points,
                Probed::Grid => ProbeKind::Grid,
            },
            cases: report
                .cases
                .into_iter()
                .map(|c| ValidateCase {
                    k: Matrix3::from_core(&c.k),
                    max_deviation_px: c.max_deviation_px,
                    max_deviation_g: c.max_deviation_g,
                    at_t: c.at_t,
                    error: c.error,
                })
                .collect(),
            checks: report
                .checks
                .into_iter()
                .map(|c| ValidateCheck {
                    name: c.name.to_string(),
                    ok: c.ok,
                    detail: c.detail,
                })
                .collect(),
        }
    }
}

/// The work of a request: every sample of every probe point, planned once with K̂ and
/// once with each reference (25 grid points probe a `g0`).
fn work(req: &Validation) -> usize {
    let references = req.references.as_ref().map_or(4, Vec::len);
    req.timing
        .count()
        .saturating_mul(req.points.as_ref().map_or(25, |(initial, _)| initial.len()))
        .saturating_mul(references.saturating_add(1))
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
    let req = Validation::from(req);
    ticket.reserve(cost::validate(&req), "references")?;
    let bounds = state.limits.bounds();
    compute(work(&req) > LARGE_VALIDATION, ticket, move || {
        let report = sensitivity::run(&req, &bounds, deadline)?;
        whole(syntax, &ValidateResponse::from(report), "k_hat")
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::path::collineation::MotionRequest;

    fn k_hat() -> crate::geometry::linalg::Mat3 {
        Matrix3([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]).core()
    }

    #[test]
    fn the_work_of_a_validation_counts_its_references() {
        let validation = |references: Option<usize>| Validation {
            g0: None,
            points: None,
            k_hat: k_hat(),
            references: references.map(|n| vec![k_hat(); n]),
            motion: MotionRequest::Auto,
            timing: Timing {
                samples: Some(11),
                ..Timing::default()
            },
            tolerance_px: None,
            tolerance: None,
            normal_hint: None,
        };
        assert_eq!(work(&validation(None)), 11 * 25 * 5);
        assert_eq!(work(&validation(Some(19_000))), 11 * 25 * 19_001);
    }
}

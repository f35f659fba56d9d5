//! The routes: the three planning endpoints behind the bearer token, and health,
//! readiness, metrics, the OpenAPI document and Swagger UI, always open.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use subtle::ConstantTimeEq;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

use super::docs::ApiDoc;
use super::endpoints::{collineation_path, feature_trajectories, validate};
use super::errors::{bare_status, ApiError};
use super::state::{AppState, WORK_BUDGET_HELD, WORK_IN_FLIGHT};
use super::wire::{Health, Problem};

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "operations", responses((status = 200, description = "The process answers", body = Health)))]
async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: 503 once shutdown has begun.
#[utoipa::path(get, path = "/readyz", tag = "operations", responses(
    (status = 200, description = "Ready for requests", body = Health),
    (status = 503, description = "Shutting down", body = Problem, content_type = "application/problem+json")
))]
async fn readyz(State(state): State<Arc<AppState>>) -> Response {
    if state.is_ready() {
        Json(Health {
            status: "ready".into(),
        })
        .into_response()
    } else {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not-ready",
            "Not ready",
            "the server is shutting down",
        )
        .into_response()
    }
}

/// Prometheus text exposition.
#[utoipa::path(get, path = "/metrics", tag = "operations", responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain")))]
async fn metrics_text(State(state): State<Arc<AppState>>) -> Response {
    metrics::with_local_recorder(&state.metrics, || {
        metrics::gauge!(WORK_IN_FLIGHT).set(state.admission.in_flight() as f64);
        metrics::gauge!(WORK_BUDGET_HELD).set(state.admission.budget_held_bytes() as f64);
    });
    let handle = state.metrics.handle();
    handle.run_upkeep();
    let mut r = handle.render().into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    r
}

/// The bearer token of `Authorization`, the scheme's name in any case (RFC 9110 §11.1).
fn bearer_token(value: &HeaderValue) -> Option<&[u8]> {
    let value = value.to_str().ok()?.trim_start();
    let (scheme, token) = value.split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim().as_bytes())
}

/// 401 unless the request carries the configured token (compared in constant time).
async fn require_bearer(State(state): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    if let Some(token) = state.token() {
        let given = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(bearer_token);
        if !given.is_some_and(|g| bool::from(g.ct_eq(token))) {
            return ApiError::unauthorized().into_response();
        }
    }
    next.run(req).await
}

fn planning_routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(collineation_path::post_collineation_path))
        .routes(routes!(feature_trajectories::post_feature_trajectories))
        .routes(routes!(validate::post_validate))
}

fn ops_routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics_text))
}

/// The OpenAPI document of every route, generated from the handlers' types.
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut doc = planning_routes().merge(ops_routes()).split_for_parts().1;
    super::docs::finish(&mut doc);
    doc
}

/// The whole document as pretty JSON (what `servopath openapi` prints and
/// `openapi/openapi.json` holds).
pub fn openapi_json() -> String {
    let mut s = openapi()
        .to_pretty_json()
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    s.push('\n');
    s
}

/// Every route, with `state`; the planning routes behind the token check (their
/// admission is their handlers' first extractor, `api/extract.rs`).
pub fn router(state: Arc<AppState>) -> Router {
    let (planning_router, _) = planning_routes().split_for_parts();
    let (ops, _) = ops_routes().split_for_parts();
    let planning_router = planning_router.route_layer(middleware::from_fn_with_state(
        state.clone(),
        require_bearer,
    ));
    Router::new()
        .merge(planning_router)
        .merge(ops)
        .with_state(state)
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi()))
        .fallback(|| async { bare_status(StatusCode::NOT_FOUND) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearer_scheme_is_matched_in_any_case() {
        let token =
            |v: &'static str| bearer_token(&HeaderValue::from_static(v)).map(<[u8]>::to_vec);
        let s3cret = Some(b"s3cret".to_vec());
        assert_eq!(token("Bearer s3cret"), s3cret);
        assert_eq!(token("bearer s3cret"), s3cret);
        assert_eq!(token("BEARER  s3cret "), s3cret);
        assert_eq!(token("Basic s3cret"), None);
        assert_eq!(token("Bearers3cret"), None);
    }
}

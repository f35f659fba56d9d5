//! The server: routes, layers, limits, metrics, auth, readiness and graceful shutdown.

mod admission;
mod budget;
pub mod connections;
mod deadline;
pub(crate) mod metrics;
mod observe;
mod scope;
mod turns;

use std::convert::Infallible;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use tokio::net::TcpListener;
use tower::{Service, ServiceBuilder};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

use crate::api::docs::ApiDoc;
use crate::api::errors::{bare_status, ApiError, PROBLEM_JSON};
use crate::api::handlers;
use crate::api::types::Health;
use crate::config::Config;
use admission::Admission;
pub use budget::Budget;
use metrics::Metrics;
#[cfg(test)]
pub(crate) use scope::run_in;
pub use scope::Current;

/// Per-request limits the handlers enforce.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub max_body_bytes: usize,
    pub max_samples: usize,
    pub max_output: usize,
}

/// Shared server state: read-only but for the readiness flag and the work budget.
pub struct AppState {
    pub limits: Limits,
    pub metrics: Arc<Metrics>,
    pub ready: AtomicBool,
    /// Large work in flight (`server/budget.rs`): `--max-output` point-samples at once.
    pub large_work: Budget,
    /// Large request bodies being read (`api/errors.rs`, [`crate::api::errors::LARGE_BODY`]):
    /// `--body-budget-bytes` at once.
    pub large_bodies: Budget,
}

/// The routes whose metrics are labelled by name; anything else is `other`.
/// (The planning routes come first.)
pub(crate) const ROUTES: [&str; 7] = [
    "/collineation-path",
    "/feature-trajectories",
    "/validate",
    "/healthz",
    "/readyz",
    "/metrics",
    "/openapi.json",
];
/// The planning routes: authenticated and limited in concurrency (`server/admission.rs`).
const PLANNING: &[&str] = ROUTES.split_at(3).0;
/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "operations", responses((status = 200, body = Health)))]
async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: 503 once shutdown has begun.
#[utoipa::path(get, path = "/readyz", tag = "operations", responses(
    (status = 200, body = Health),
    (status = 503, description = "Shutting down", body = crate::api::types::Problem, content_type = "application/problem+json")
))]
async fn readyz(State(current): State<Current>) -> Response {
    let ready = match current.with(|state| state.ready.load(Ordering::Relaxed)) {
        Ok(ready) => ready,
        Err(e) => return e.into_response(),
    };
    if ready {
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
async fn metrics_text(State(current): State<Current>) -> Response {
    let mut r = match current.with(|state| state.metrics.render()) {
        Ok(text) => text.into_response(),
        Err(e) => return e.into_response(),
    };
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    r
}

/// The planning endpoints (auth and the concurrency limit apply to these, by path:
/// [`PLANNING`]).
fn planning_routes() -> OpenApiRouter<Current> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(handlers::post_collineation_path))
        .routes(routes!(handlers::post_feature_trajectories))
        .routes(routes!(handlers::post_validate))
}

/// Health, readiness and metrics: always open.
fn ops_routes() -> OpenApiRouter<Current> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics_text))
}

/// The OpenAPI document of every route, generated from the handlers' types.
pub fn openapi() -> utoipa::openapi::OpenApi {
    planning_routes().merge(ops_routes()).split_for_parts().1
}

/// Turn bare error statuses from axum and tower (unknown route, wrong method, timeout)
/// into problem+json, keeping their other headers.
fn problem_for_bare_errors(response: Response) -> Response {
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes() == PROBLEM_JSON.as_bytes());
    if status.as_u16() < 400 || is_problem {
        return response;
    }
    let (parts, _) = response.into_parts();
    let mut fresh = bare_status(status).into_response();
    for (name, value) in parts.headers.iter() {
        if name != header::CONTENT_TYPE
            && name != header::CONTENT_LENGTH
            && !fresh.headers().contains_key(name)
        {
            fresh.headers_mut().insert(name.clone(), value.clone());
        }
    }
    fresh
}

/// The service servopath answers with: the routes, and around them every layer, and its
/// state.
///
/// The layers wrap the router as a whole (a `ServiceBuilder` stack, cloned per request
/// without allocating) rather than each route (`Router::layer` boxes every route once per
/// layer, and each box is cloned, allocating, on every request). From the outside in:
/// request id, metrics, logs and caught panics (`server/observe.rs`), problem+json for
/// bare statuses, admission (auth and concurrency, planning routes only,
/// `server/admission.rs`), the request timeout (`server/deadline.rs`), and the scope in
/// which the handlers find this server's state (`server/scope.rs`: the router itself holds
/// none, because axum clones it with each route for every request). Observation,
/// admission and the timeout are services of ours with futures of their own: axum's
/// `from_fn` would box two futures per request for each, and tower-http's request-id,
/// trace and catch-panic layers allocated about 15 times per request between them.
pub fn app(
    config: &Config,
) -> (
    impl Service<Request, Response = Response, Error = Infallible, Future: Send>
        + Clone
        + Send
        + 'static,
    Arc<AppState>,
) {
    let state = Arc::new(AppState {
        limits: Limits {
            max_body_bytes: config.max_body_bytes,
            max_samples: config.max_samples,
            max_output: config.max_output,
        },
        metrics: Arc::new(Metrics::new()),
        ready: AtomicBool::new(true),
        large_work: Budget::new(config.max_output),
        large_bodies: Budget::new(config.body_budget_bytes),
    });
    let admission = Admission::new(
        PLANNING,
        config.auth_token.as_deref(),
        config.concurrency_limit,
    );
    let (planning, mut api) = planning_routes().split_for_parts();
    let (ops, ops_api) = ops_routes().split_for_parts();
    api.merge(ops_api);
    let docs: Router = SwaggerUi::new("/docs").url("/openapi.json", api).into();
    let router = Router::new()
        .merge(planning.with_state(Current))
        .merge(ops.with_state(Current))
        .merge(docs);
    let app = ServiceBuilder::new()
        .layer(observe::layer(&state.metrics))
        .map_response(problem_for_bare_errors)
        .layer(admission.layer())
        .layer(deadline::layer(config.request_timeout()))
        .layer(scope::layer(&state))
        .service(router);
    (app, state)
}

/// Serve on `listener` until `shutdown` resolves, then finish the requests in flight
/// (at most the configured grace period).
pub async fn serve(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (app, state) = app(&config);
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let signal_state = state.clone();
    let signal = async move {
        shutdown.await;
        signal_state.ready.store(false, Ordering::Relaxed);
        tracing::info!("shutdown requested: finishing requests in flight");
        let _ = tx.send(());
    };
    let grace = config.shutdown_grace();
    let serving = connections::Serving {
        workers: config.workers.unwrap_or_else(connections::default_workers),
        header_timeout: config.header_timeout(),
        send_timeout: config.send_timeout(),
        core_turns: config.core_turns == crate::config::CoreTurns::Auto,
    };
    let server = connections::serve_connections(listener, app, serving, signal);
    let result = tokio::select! {
        r = server => r,
        _ = async { let _ = rx.await; tokio::time::sleep(grace).await } => {
            tracing::warn!("grace period over: exiting with requests still in flight");
            Ok(())
        }
    };
    tracing::info!("servopath stopped");
    result
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

//! The server: the layers around the routes, the accept loop, and shutdown.
//!
//! From the outside in, every request passes: its `x-request-id` (the caller's, else a
//! UUID, echoed on the answer), one span and one log line (method, matched route,
//! request id, status, latency), the metrics, problem+json for the bare statuses of
//! axum and tower-http, `Connection: close` while draining, the request-head limit
//! (431), the request timeout (503), the body limit (413) and a caught panic (500). The
//! planning routes add the bearer token (`api/routes.rs`), then admission, held until the
//! work ends (`api/admission.rs`). Requests from a socket are checked for one `Host`
//! (400) before all of it.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, HeaderName, HeaderValue, StatusCode, Version};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use tracing::Span;

use crate::api::errors::{bare_status, ApiError, PROBLEM_JSON};
use crate::api::routes;
use crate::api::state::{AppState, LATENCY, REQUESTS};
use crate::config::Config;

/// The largest request head (request line and headers) answered: 431 beyond.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;
/// hyper's read buffer: a head that does not fit gets hyper's own 431, with no body.
/// Twice [`MAX_HEAD_BYTES`], so that the heads just over the limit get a problem+json
/// 431 of ours, and so that each connection holds at most this much of an unfinished
/// head.
const READ_BUFFER_BYTES: usize = 2 * MAX_HEAD_BYTES;
/// How often the metrics' histograms are drained into their buckets.
const METRICS_UPKEEP: Duration = Duration::from_secs(5);

static X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// The service servopath answers with, and its state.
pub fn app(config: &Config) -> (Router, Arc<AppState>) {
    let state = AppState::new(config.limits(), config.auth_token.as_deref());
    let routes = routes::router(state.clone());
    (with_layers(routes, &state, config), state)
}

/// `routes` inside every layer but admission (see the module's doc), with `state`'s
/// metrics.
pub fn with_layers(routes: Router, state: &Arc<AppState>, config: &Config) -> Router {
    let trace = TraceLayer::new_for_http()
        .make_span_with(|req: &Request| {
            let route = req
                .extensions()
                .get::<MatchedPath>()
                .map_or("other", MatchedPath::as_str);
            let id = req.headers().get(&X_REQUEST_ID).and_then(|v| v.to_str().ok());
            tracing::info_span!("request", method = %req.method(), route, request_id = id.unwrap_or("-"))
        })
        .on_request(())
        .on_response(|res: &Response, latency: Duration, _: &Span| {
            let (status, latency_ms) = (res.status().as_u16(), latency.as_secs_f64() * 1e3);
            if res.status() == StatusCode::SERVICE_UNAVAILABLE {
                tracing::warn!(status, latency_ms, "answered 503");
            } else if res.status().is_server_error() {
                tracing::error!(status, latency_ms, "answered with a server error");
            } else {
                tracing::debug!(status, latency_ms, "answered");
            }
        })
        .on_failure(());
    routes
        .layer(CatchPanicLayer::custom(
            |panic: Box<dyn std::any::Any + Send>| {
                let message = panic
                    .downcast_ref::<&str>()
                    .copied()
                    .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
                    .unwrap_or("(not a string)");
                tracing::error!("the handler panicked: {message}");
                bare_status(StatusCode::INTERNAL_SERVER_ERROR).into_response()
            },
        ))
        .layer(RequestBodyLimitLayer::new(config.max_body_bytes))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            config.limits().request_timeout,
        ))
        .layer(middleware::from_fn(limit_head))
        .layer(middleware::map_response(problem_for_bare_errors))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            close_while_draining,
        ))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            record_metrics,
        ))
        .layer(trace)
        .layer(PropagateRequestIdLayer::new(X_REQUEST_ID.clone()))
        .layer(SetRequestIdLayer::new(
            X_REQUEST_ID.clone(),
            MakeRequestUuid,
        ))
}

/// Count the request and its latency, by matched route (`other` for none) and status.
async fn record_metrics(State(state): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "other".to_string(), |p| p.as_str().to_string());
    let response = next.run(req).await;
    // The status as a label without an allocation for the common ones.
    let status: metrics::SharedString = match response.status().as_u16() {
        200 => "200".into(),
        422 => "422".into(),
        503 => "503".into(),
        other => other.to_string().into(),
    };
    let labels = [
        ("route", metrics::SharedString::from(route)),
        ("status", status),
    ];
    metrics::with_local_recorder(&state.metrics, || {
        metrics::counter!(REQUESTS, &labels).increment(1);
        metrics::histogram!(LATENCY, &labels).record(start.elapsed().as_secs_f64());
    });
    response
}

/// 400 for an HTTP/1.1 request without exactly one `Host` (RFC 9112 §3.2: a proxy or
/// a virtual host would route it by a guess). Around the whole app, on the requests that
/// come from a socket ([`serve_app`]): the in-process requests of the tests have none.
async fn require_one_host(req: Request, next: Next) -> Response {
    let hosts = req.headers().get_all(header::HOST).iter().count();
    if req.version() == Version::HTTP_11 && hosts != 1 {
        let detail = if hosts == 0 {
            "an HTTP/1.1 request needs a `Host` header"
        } else {
            "an HTTP/1.1 request takes one `Host` header, not several"
        };
        tracing::debug!(hosts, "answered 400: Host");
        return ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad-host",
            "Bad Host header",
            detail,
        )
        .into_response();
    }
    next.run(req).await
}

/// While draining (after SIGTERM, for `--shutdown-delay-s`) every answer carries
/// `Connection: close`, as envoy's and nginx's do: each client leaves its connection
/// after the answer it is reading, before the listener closes, instead of sending its
/// next request on a connection that is about to be closed under it.
async fn close_while_draining(
    State(state): State<Arc<AppState>>,
    req: Request,
    next: Next,
) -> Response {
    let mut response = next.run(req).await;
    if !state.is_ready() {
        response
            .headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
    }
    response
}

/// 431 for a request whose line and headers exceed [`MAX_HEAD_BYTES`].
async fn limit_head(req: Request, next: Next) -> Response {
    let headers: usize = req
        .headers()
        .iter()
        .map(|(name, value)| name.as_str().len() + value.len() + 4)
        .sum();
    // The request line's length from the URI's parts (scheme, authority, path and query,
    // as the URI is written), without writing it out.
    let uri = req.uri();
    let target = uri.scheme_str().map_or(0, |s| s.len() + 3)
        + uri.authority().map_or(0, |a| a.as_str().len())
        + uri.path_and_query().map_or(1, |p| p.as_str().len());
    let line = target + 16;
    if headers + line > MAX_HEAD_BYTES {
        return bare_status(StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE).into_response();
    }
    next.run(req).await
}

/// Bare error statuses from axum and tower-http (wrong method, body limit, timeout) as
/// problem+json, keeping their other headers.
async fn problem_for_bare_errors(response: Response) -> Response {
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

/// [`Config::send_timeout`] on one connection: without it a client that stops reading
/// keeps its connection for ever (its kernel answers the probes of its closed window).
#[cfg(target_os = "linux")]
fn set_send_timeout(tcp: &TcpStream, timeout: Duration) {
    // The option counts whole milliseconds, and 0 would mean the kernel's default.
    let timeout = timeout.max(Duration::from_millis(1));
    if let Err(e) = socket2::SockRef::from(tcp).set_tcp_user_timeout(Some(timeout)) {
        tracing::debug!("cannot set TCP_USER_TIMEOUT: {e}");
    }
}

/// Elsewhere the kernel's own timeouts apply (none for a closed window).
#[cfg(not(target_os = "linux"))]
fn set_send_timeout(_: &TcpStream, _: Duration) {}

/// Serve on `listener` until `shutdown` resolves; then `/readyz` answers 503 while
/// every request is still served for `--shutdown-delay-s`; then stop accepting and wait
/// at most `--shutdown-grace-s` for the requests in flight.
///
/// The accept loop is axum's `serve-with-hyper` example: `axum::serve` has no setting
/// for the header read timeout or the largest request head.
pub async fn serve(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (app, state) = app(&config);
    serve_app(listener, &config, app, state, shutdown).await
}

/// [`serve`] with any app and its state (the benchmark's ceiling serves through here).
pub async fn serve_app(
    listener: TcpListener,
    config: &Config,
    app: Router,
    state: Arc<AppState>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let upkeep = {
        let handle = state.metrics.handle();
        tokio::spawn(async move {
            let mut every = tokio::time::interval(METRICS_UPKEEP);
            loop {
                every.tick().await;
                handle.run_upkeep();
            }
        })
    };
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(config.header_timeout())
        .max_buf_size(READ_BUFFER_BYTES);
    let app = app.layer(middleware::from_fn(require_one_host));
    let graceful = GracefulShutdown::new();
    let delay = config.shutdown_delay();
    let draining = {
        let state = state.clone();
        async move {
            shutdown.await;
            state.set_not_ready();
            tracing::info!(
                delay_s = delay.as_secs_f64(),
                "shutdown requested: /readyz answers 503, still serving"
            );
            tokio::time::sleep(delay).await;
        }
    };
    tokio::pin!(draining);
    loop {
        let tcp = tokio::select! {
            biased;
            () = &mut draining => break,
            accepted = listener.accept() => match accepted {
                Ok((tcp, _)) => tcp,
                Err(e) => {
                    // Out of file descriptors, say: wait a little rather than spin.
                    tracing::warn!("accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        // Without TCP_NODELAY the tail of an answer waits for the client's ACK (Nagle).
        let _ = tcp.set_nodelay(true);
        set_send_timeout(&tcp, config.send_timeout());
        let service = TowerToHyperService::new(app.clone());
        let connection = graceful.watch(http.serve_connection(TokioIo::new(tcp), service));
        tokio::spawn(async move {
            if let Err(e) = connection.await {
                tracing::trace!("connection ended: {e}");
            }
        });
    }
    drop(listener);
    tracing::info!("no longer accepting: finishing the requests in flight");
    match tokio::time::timeout(config.shutdown_grace(), graceful.shutdown()).await {
        Ok(()) => tracing::info!("servopath stopped"),
        Err(_) => tracing::warn!("grace period over: exiting with requests still in flight"),
    }
    upkeep.abort();
    Ok(())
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

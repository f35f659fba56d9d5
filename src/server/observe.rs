//! What the server notes about every request, in one tower service: its `x-request-id`,
//! its metrics (route, status, latency), its log lines, and a panic caught and answered
//! with a 500 problem.
//!
//! These were four tower-http layers (`SetRequestId`, `PropagateRequestId`, `Trace`,
//! `CatchPanic`) and one of ours. Issue 6 asks for no per-request allocation beyond the
//! response, and between them those layers allocated about 10 times and reallocated 5
//! times per request (`bench/allocs.sh`): the UUID as a `String`, the request-id
//! extension's map, the header clone onto the response, the span's fields formatted
//! into a growing `String`, and the response body boxed twice more. Here a generated id
//! costs one allocation (its header value) and the rest none.

use std::any::Any;
use std::convert::Infallible;
use std::future::Future;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use axum::extract::Request;
use axum::http::{HeaderName, HeaderValue, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use pin_project_lite::pin_project;
use tower::layer::{layer_fn, Layer};
use tower::Service;
use tracing::Span;

use super::metrics::{route_label, Metrics, RouteLabel};
use crate::api::errors::bare_status;

/// The request id header: the caller's when given, else a UUID v4 of ours; echoed on the
/// response either way.
pub static X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// The layer that wraps every request in [`Observe`], recording into `metrics`.
pub fn layer<S>(metrics: &Arc<Metrics>) -> impl Layer<S, Service = Observe<S>> + Clone {
    let metrics = metrics.clone();
    layer_fn(move |inner| Observe {
        inner,
        metrics: metrics.clone(),
    })
}

/// Request id, metrics, logs and caught panics around `S` (see the module's doc).
#[derive(Clone)]
pub struct Observe<S> {
    inner: S,
    metrics: Arc<Metrics>,
}

/// A fresh request id: a UUID v4 in its hyphenated text form, written on the stack.
fn new_request_id() -> HeaderValue {
    let mut text = [0u8; uuid::fmt::Hyphenated::LENGTH];
    let id = uuid::Uuid::new_v4().hyphenated().encode_lower(&mut text);
    // A UUID's text is ASCII hex digits and hyphens, a valid header value.
    HeaderValue::from_str(id).unwrap_or_else(|_| HeaderValue::from_static("-"))
}

impl<S> Service<Request> for Observe<S>
where
    S: Service<Request, Response = Response, Error = Infallible>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = Observed<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        let start = Instant::now();
        // A header value read by hyper shares the connection's buffer: cloning it
        // counts a reference, it does not allocate.
        let request_id = match req.headers().get(&X_REQUEST_ID) {
            Some(given) => given.clone(),
            None => new_request_id(),
        };
        let method = req.method().clone();
        let uri = req.uri().clone();
        // At DEBUG, so that at the default level (info) the span is never built and
        // its fields never formatted; the lines logged below carry the same fields.
        let span = tracing::debug_span!(
            "request",
            method = %method,
            path = %uri.path(),
            request_id = %Shown(&request_id),
        );
        let route = route_label(uri.path());
        let inner = {
            let _entered = span.enter();
            // A panic while the handler's future is made is caught as one while it runs.
            catch_unwind(AssertUnwindSafe(|| self.inner.call(req)))
        };
        Observed {
            inner: match inner {
                Ok(future) => Inner::Running { future },
                Err(payload) => Inner::Panicked {
                    payload: Some(payload),
                },
            },
            request: Some(Noted {
                request_id,
                method,
                uri,
                route,
                start,
            }),
            span,
            metrics: self.metrics.clone(),
        }
    }
}

/// A header value as text in logs: `-` when it is not visible ASCII.
struct Shown<'a>(&'a HeaderValue);

impl std::fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0.to_str().unwrap_or("-"))
    }
}

/// What [`Observed`] keeps of the request until its response.
struct Noted {
    request_id: HeaderValue,
    method: Method,
    uri: Uri,
    route: RouteLabel,
    start: Instant,
}

pin_project! {
    /// The inner service's future, or the panic that came instead of it (its payload,
    /// taken when answered).
    #[project = InnerProj]
    enum Inner<F> {
        Running { #[pin] future: F },
        Panicked { payload: Option<Box<dyn Any + Send>> },
    }
}

pin_project! {
    /// The inner answer, observed when it is ready.
    pub struct Observed<F> {
        #[pin]
        inner: Inner<F>,
        request: Option<Noted>,
        span: Span,
        metrics: Arc<Metrics>,
    }
}

/// The text of a panic's payload, as `panic!` gives it.
fn panic_message(payload: &(dyn Any + Send)) -> &str {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(not a string)")
}

impl<F> Future for Observed<F>
where
    F: Future<Output = Result<Response, Infallible>>,
{
    type Output = Result<Response, Infallible>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        let _entered = this.span.enter();
        let polled = match this.inner.project() {
            InnerProj::Running { future } => catch_unwind(AssertUnwindSafe(|| future.poll(cx))),
            InnerProj::Panicked { payload } => {
                Err(payload.take().unwrap_or_else(|| Box::new("polled again")))
            }
        };
        let mut response = match polled {
            Ok(Poll::Pending) => return Poll::Pending,
            Ok(Poll::Ready(Ok(response))) => response,
            Err(payload) => {
                if let Some(noted) = this.request.as_ref() {
                    tracing::error!(
                        method = %noted.method,
                        path = %noted.uri.path(),
                        request_id = %Shown(&noted.request_id),
                        "the handler panicked: {}",
                        panic_message(payload.as_ref()),
                    );
                }
                bare_status(StatusCode::INTERNAL_SERVER_ERROR).into_response()
            }
        };
        // Ready at most once: a future polled again after its answer answers 500 (and
        // is neither recorded nor logged a second time).
        let Some(noted) = this.request.take() else {
            return Poll::Ready(Ok(response));
        };
        let status = response.status();
        let latency = noted.start.elapsed();
        this.metrics.record(noted.route, status.as_u16(), latency);
        let latency_ms = latency.as_secs_f64() * 1e3;
        let (method, path, id) = (&noted.method, noted.uri.path(), Shown(&noted.request_id));
        // One line per answer, with the same fields at every level.
        macro_rules! answered {
            ($level:ident, $message:literal) => {
                tracing::$level!(%method, path, request_id = %id, status = status.as_u16(), latency_ms, $message)
            };
        }
        if status == StatusCode::SERVICE_UNAVAILABLE {
            answered!(warn, "answered 503");
        } else if status.is_server_error() {
            answered!(error, "answered with a server error");
        } else {
            answered!(debug, "answered");
        }
        response
            .headers_mut()
            .insert(X_REQUEST_ID.clone(), noted.request_id);
        Poll::Ready(Ok(response))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::{to_bytes, Body};
    use axum::http::header;
    use tower::{service_fn, ServiceExt};

    fn observed<S>(inner: S) -> (Observe<S>, Arc<Metrics>) {
        let metrics = Arc::new(Metrics::new());
        (layer(&metrics).layer(inner), metrics)
    }

    fn request(path: &str) -> Request {
        Request::builder().uri(path).body(Body::empty()).unwrap()
    }

    /// The request counter of `route` and `status`, as /metrics shows it.
    fn count(metrics: &Metrics, route: &str, status: u16) -> Option<u64> {
        let key =
            format!("servopath_http_requests_total{{route=\"{route}\",status=\"{status}\"}} ");
        let text = metrics.render();
        let line = text.lines().find(|l| l.starts_with(&key))?;
        line[key.len()..].parse().ok()
    }

    async fn ok(_: Request) -> Result<Response, Infallible> {
        Ok(StatusCode::OK.into_response())
    }

    #[tokio::test]
    async fn generates_a_uuid_or_echoes_the_callers_id_and_records_the_request() {
        let (service, metrics) = observed(service_fn(ok));
        let r = service.clone().oneshot(request("/healthz")).await.unwrap();
        let id = r.headers()[&X_REQUEST_ID].to_str().unwrap();
        let parsed = uuid::Uuid::parse_str(id).unwrap();
        assert_eq!(parsed.get_version_num(), 4, "{id}");
        assert_eq!(
            id,
            parsed.hyphenated().to_string(),
            "hyphenated, lower case"
        );
        let other = service.clone().oneshot(request("/healthz")).await.unwrap();
        assert_ne!(other.headers()[&X_REQUEST_ID], id, "a fresh id per request");

        let mut given = request("/readyz");
        given
            .headers_mut()
            .insert(&X_REQUEST_ID, HeaderValue::from_static("cell-7-req-42"));
        let r = service.oneshot(given).await.unwrap();
        assert_eq!(r.headers()[&X_REQUEST_ID], "cell-7-req-42");
        assert_eq!(count(&metrics, "/healthz", 200), Some(2));
        assert_eq!(count(&metrics, "/readyz", 200), Some(1));
    }

    async fn problem_of(r: Response) -> (StatusCode, String, String) {
        let status = r.status();
        let kind = r.headers()[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .to_string();
        let body = to_bytes(r.into_body(), 1 << 16).await.unwrap();
        (status, kind, String::from_utf8(body.to_vec()).unwrap())
    }

    #[tokio::test]
    async fn a_panic_in_the_handlers_future_is_a_500_problem_recorded_and_with_an_id() {
        let (service, metrics) = observed(service_fn(|_: Request| async {
            if true {
                panic!("boom in the future");
            }
            Ok::<_, Infallible>(StatusCode::OK.into_response())
        }));
        let r = service.oneshot(request("/validate")).await.unwrap();
        assert!(r.headers().contains_key(&X_REQUEST_ID));
        let (status, kind, body) = problem_of(r).await;
        assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(kind, crate::api::errors::PROBLEM_JSON);
        assert!(body.contains("\"status\":500"), "{body}");
        assert_eq!(count(&metrics, "/validate", 500), Some(1));
    }

    #[tokio::test]
    async fn a_panic_while_the_future_is_made_is_caught_as_well() {
        let (service, metrics) = observed(service_fn(
            |_: Request| -> std::future::Ready<Result<Response, Infallible>> {
                panic!("boom in call")
            },
        ));
        let r = service.oneshot(request("/nowhere")).await.unwrap();
        let (status, kind, _) = problem_of(r).await;
        assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(kind, crate::api::errors::PROBLEM_JSON);
        assert_eq!(count(&metrics, "other", 500), Some(1));
    }
}

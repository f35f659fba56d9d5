//! How a handler reaches the state of the server answering it: through a task-local set
//! around each request's future, not held by the router.
//!
//! Why not axum's `with_state(Arc<AppState>)`: axum clones a route's boxed service for
//! every request (`MethodRouter::call_with_state`), and a route whose handler holds an
//! `Arc<AppState>` allocates a box of 8 bytes for each clone. Issue 6 asks for no
//! per-request allocation beyond the response. With the router's state of no size
//! ([`Current`]) that box allocates nothing, as the ceiling's routes (state `()`) show.
//!
//! [`Scope`], a layer right around the router, sets the task-local `STATE` for each
//! request's future (tokio's `task_local!`): every poll swaps the `Arc` into a
//! thread-local and back, without allocating. Each server's `Scope` holds its own state,
//! so several servers in one process (the tests) each see theirs.
//!
//! The router makes a handler's future without running it, and the extractors run when
//! it is polled, inside the scope. A handler called outside one answers 500 (the
//! `scope_is_what_the_handlers_read` test).

use std::convert::Infallible;
use std::sync::Arc;
use std::task::{Context, Poll};

use axum::extract::Request;
use axum::http::StatusCode;
use axum::response::Response;
use tokio::task::futures::TaskLocalFuture;
use tower::layer::{layer_fn, Layer};
use tower::Service;

use super::{AppState, Budget, Limits};
use crate::api::errors::{ApiError, BodyLimit};

tokio::task_local! {
    /// The state of the server whose request this task is answering (set by [`Scope`]).
    static STATE: Arc<AppState>;
}

/// The routers' state: no data, the way to the [`AppState`] of the server answering the
/// request (see the module's doc).
#[derive(Debug, Clone, Copy, Default)]
pub struct Current;

impl Current {
    /// `f` of the answering server's state; a 500 problem outside a [`Scope`].
    pub fn with<R>(self, f: impl FnOnce(&AppState) -> R) -> Result<R, ApiError> {
        STATE.try_with(|state| f(state)).map_err(|_| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "error",
                "Internal server error",
                "the server's state is not set for this request (a handler was called \
                 outside the server's scope layer)",
            )
        })
    }

    /// The answering server's per-request limits.
    pub fn limits(self) -> Result<Limits, ApiError> {
        self.with(|state| state.limits)
    }
}

/// `--max-body-bytes` and the body budget of the answering server, for the JSON
/// extractor (`api/errors.rs`).
impl BodyLimit for Current {
    fn max_body_bytes(&self) -> Result<usize, ApiError> {
        self.limits().map(|limits| limits.max_body_bytes)
    }

    fn body_budget(&self) -> Result<Option<Budget>, ApiError> {
        self.with(|state| Some(state.large_bodies.clone()))
    }
}

/// `future`, run in `state`'s scope (for unit tests of code that reads [`Current`]).
#[cfg(test)]
pub(crate) async fn run_in<F: std::future::Future>(state: Arc<AppState>, future: F) -> F::Output {
    STATE.scope(state, future).await
}

/// The layer that runs each request of a service in `state`'s scope.
pub fn layer<S>(state: &Arc<AppState>) -> impl Layer<S, Service = Scope<S>> + Clone {
    let state = state.clone();
    layer_fn(move |inner| Scope {
        inner,
        state: state.clone(),
    })
}

/// `S`, each of whose requests sees `state` as [`Current`].
#[derive(Clone)]
pub struct Scope<S> {
    inner: S,
    state: Arc<AppState>,
}

impl<S> Service<Request> for Scope<S>
where
    S: Service<Request, Response = Response, Error = Infallible>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = TaskLocalFuture<Arc<AppState>, S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        STATE.scope(self.state.clone(), self.inner.call(req))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::metrics::Metrics;
    use axum::body::Body;
    use axum::extract::State;
    use axum::routing::get;
    use axum::Router;
    use std::sync::atomic::AtomicBool;
    use tower::ServiceExt;

    fn state(max_samples: usize) -> Arc<AppState> {
        Arc::new(AppState {
            limits: Limits {
                max_body_bytes: 1,
                max_samples,
                max_output: 1,
            },
            metrics: Arc::new(Metrics::new()),
            ready: AtomicBool::new(true),
            large_work: crate::server::Budget::new(1),
            large_bodies: crate::server::Budget::new(1),
        })
    }

    async fn max_samples(State(current): State<Current>) -> Result<String, ApiError> {
        Ok(current.limits()?.max_samples.to_string())
    }

    async fn answer(
        service: impl Service<Request, Response = Response, Error = Infallible>,
    ) -> (StatusCode, String) {
        let request = Request::builder().uri("/").body(Body::empty()).unwrap();
        let response = service.oneshot(request).await.unwrap();
        let status = response.status();
        let body = axum::body::to_bytes(response.into_body(), 1 << 16)
            .await
            .unwrap();
        (status, String::from_utf8(body.to_vec()).unwrap())
    }

    #[tokio::test]
    async fn scope_is_what_the_handlers_read() {
        let router = Router::new()
            .route("/", get(max_samples))
            .with_state(Current);
        // Two servers' scopes around the same router: each request sees its own.
        let (a, b) = (state(7), state(9));
        assert_eq!(
            answer(layer(&a).layer(router.clone())).await,
            (StatusCode::OK, "7".into())
        );
        assert_eq!(
            answer(layer(&b).layer(router.clone())).await,
            (StatusCode::OK, "9".into())
        );
        // Outside any scope: a 500 problem, not a panic.
        let (status, body) = answer(router).await;
        assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR);
        assert!(body.contains("not set for this request"), "{body}");
    }
}

//! The request timeout (`--request-timeout-s`): a request not answered within it is
//! dropped and answered 503 (made problem+json by the layer above).
//!
//! A service of ours rather than tower-http's `TimeoutLayer` or tower's `Timeout`:
//! - tower-http's polls its timer before the request, so every request registers a
//!   timer on the worker's wheel and takes it out again (the wheel's lock twice, a
//!   uprobe on tokio's `reregister` counted 2,012 for 2,000 requests);
//! - tower's polls the request first, as this one does, but fails with a boxed error,
//!   which this stack (errors `Infallible` end to end) could only turn into a response
//!   through axum's `HandleError`, which boxes every request's future.
//!
//! Here the request is polled first and the timer only when the request has to wait: a
//! request answered within its first poll never touches the timer wheel.

use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::extract::Request;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use pin_project_lite::pin_project;
use tokio::time::Sleep;
use tower::layer::{layer_fn, Layer};
use tower::Service;

/// The layer that gives each request of a service at most `timeout`.
pub fn layer<S>(timeout: Duration) -> impl Layer<S, Service = Deadline<S>> + Clone {
    layer_fn(move |inner| Deadline { inner, timeout })
}

/// `S`, with at most `timeout` for each request.
#[derive(Clone)]
pub struct Deadline<S> {
    inner: S,
    timeout: Duration,
}

impl<S> Service<Request> for Deadline<S>
where
    S: Service<Request, Response = Response, Error = Infallible>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = DeadlineFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        DeadlineFuture {
            inner: self.inner.call(req),
            // The deadline is set now; the timer is registered at its first poll.
            sleep: tokio::time::sleep(self.timeout),
        }
    }
}

pin_project! {
    /// The request's answer, or 503 once its deadline has passed.
    pub struct DeadlineFuture<F> {
        #[pin]
        inner: F,
        #[pin]
        sleep: Sleep,
    }
}

impl<F> Future for DeadlineFuture<F>
where
    F: Future<Output = Result<Response, Infallible>>,
{
    type Output = Result<Response, Infallible>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        if let Poll::Ready(answer) = this.inner.poll(cx) {
            return Poll::Ready(answer);
        }
        std::task::ready!(this.sleep.poll(cx));
        Poll::Ready(Ok(StatusCode::SERVICE_UNAVAILABLE.into_response()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::ServiceExt;

    fn request() -> Request {
        Request::builder()
            .uri("/")
            .body(axum::body::Body::empty())
            .unwrap()
    }

    #[tokio::test]
    async fn a_late_request_is_answered_503_and_a_prompt_one_is_not() {
        let slow = tower::service_fn(|_: Request| async {
            tokio::time::sleep(Duration::from_millis(200)).await;
            Ok::<_, Infallible>(StatusCode::OK.into_response())
        });
        let late = layer(Duration::from_millis(20))
            .layer(slow)
            .oneshot(request())
            .await
            .unwrap();
        assert_eq!(late.status(), StatusCode::SERVICE_UNAVAILABLE);

        let answered = layer(Duration::from_secs(10))
            .layer(slow)
            .oneshot(request())
            .await
            .unwrap();
        assert_eq!(answered.status(), StatusCode::OK);
    }

    #[tokio::test]
    async fn an_answer_ready_when_first_polled_is_given_even_past_the_deadline() {
        // The request is polled before the timer: ready at its first poll, it is
        // answered, though its deadline passed before that poll.
        let prompt = tower::service_fn(|_: Request| async {
            Ok::<_, Infallible>(StatusCode::OK.into_response())
        });
        let mut service = layer(Duration::from_millis(1)).layer(prompt);
        let answer = service.ready().await.unwrap().call(request());
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert_eq!(answer.await.unwrap().status(), StatusCode::OK);
    }
}

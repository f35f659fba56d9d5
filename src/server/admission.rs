//! Admission to the planning routes: the bearer token when one is configured, then a slot
//! under the concurrency limit (503 with `Retry-After` beyond it; never a queue). Other
//! routes (health, readiness, metrics, docs) are always open.
//!
//! A tower service with a future of its own, so that admission neither boxes (as axum's
//! `from_fn` does, twice per request) nor locks (as a semaphore's release does).

use std::convert::Infallible;
use std::future::{ready, Future, Ready};
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};

use axum::extract::Request;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use pin_project_lite::pin_project;
use subtle::ConstantTimeEq;
use tower::layer::{layer_fn, Layer};
use tower::Service;

use crate::api::errors::ApiError;

/// How many guarded requests are being served, against the limit: an atomic counter.
#[derive(Debug)]
struct InFlight {
    count: AtomicUsize,
    limit: usize,
}

/// One admitted request; its slot is given back when it is dropped, that is when its
/// response future completes (or is dropped: a timed-out or abandoned request).
#[derive(Debug)]
pub struct Slot(Arc<InFlight>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.count.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Who may enter the guarded routes, and how many at once.
#[derive(Clone)]
pub struct Admission {
    guarded: &'static [&'static str],
    token: Option<Arc<[u8]>>,
    in_flight: Arc<InFlight>,
}

impl Admission {
    /// Guard the paths `guarded` with `token` (if any) and at most `limit` in flight.
    pub fn new(guarded: &'static [&'static str], token: Option<&str>, limit: usize) -> Self {
        Self {
            guarded,
            token: token.map(|t| Arc::from(t.as_bytes())),
            in_flight: Arc::new(InFlight {
                count: AtomicUsize::new(0),
                limit,
            }),
        }
    }

    /// `Ok(None)` for an open route, `Ok(Some(slot))` for an admitted guarded request,
    /// else the problem to answer (401, or 503 when every slot is taken).
    fn check(&self, req: &Request) -> Result<Option<Slot>, ApiError> {
        if !self.guarded.contains(&req.uri().path()) {
            return Ok(None);
        }
        if let Some(token) = &self.token {
            let given = req
                .headers()
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .map(str::trim);
            if !given.is_some_and(|g| bool::from(g.as_bytes().ct_eq(token))) {
                return Err(ApiError::unauthorized());
            }
        }
        let before = self.in_flight.count.fetch_add(1, Ordering::AcqRel);
        let slot = Slot(self.in_flight.clone());
        if before >= self.in_flight.limit {
            return Err(ApiError::overloaded(1)); // dropping `slot` gives the count back
        }
        Ok(Some(slot))
    }

    /// The layer that applies this admission to a service.
    pub fn layer<S>(&self) -> impl Layer<S, Service = Admit<S>> + Clone {
        let admission = self.clone();
        layer_fn(move |inner| Admit {
            inner,
            admission: admission.clone(),
        })
    }
}

/// The admission service around `S`.
#[derive(Clone)]
pub struct Admit<S> {
    inner: S,
    admission: Admission,
}

impl<S> Service<Request> for Admit<S>
where
    S: Service<Request, Response = Response, Error = Infallible>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = AdmitFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        match self.admission.check(&req) {
            Ok(slot) => AdmitFuture::Admitted {
                inner: self.inner.call(req),
                slot,
            },
            Err(problem) => AdmitFuture::Refused {
                answer: ready(Ok(problem.into_response())),
            },
        }
    }
}

pin_project! {
    /// The inner service's answer, holding the slot until it is ready; or the refusal.
    #[project = AdmitProjection]
    pub enum AdmitFuture<F> {
        Admitted { #[pin] inner: F, slot: Option<Slot> },
        Refused { answer: Ready<Result<Response, Infallible>> },
    }
}

impl<F> Future for AdmitFuture<F>
where
    F: Future<Output = Result<Response, Infallible>>,
{
    type Output = Result<Response, Infallible>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        match self.project() {
            AdmitProjection::Admitted { inner, slot } => {
                let answer = std::task::ready!(inner.poll(cx));
                slot.take(); // the response is built: the slot is free for the next request
                Poll::Ready(answer)
            }
            AdmitProjection::Refused { answer } => Pin::new(answer).poll(cx),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(path: &str, auth: Option<&str>) -> Request {
        let mut b = Request::builder().uri(path);
        if let Some(a) = auth {
            b = b.header(header::AUTHORIZATION, a);
        }
        b.body(axum::body::Body::empty()).unwrap()
    }

    #[test]
    fn slots_are_counted_and_given_back() {
        let a = Admission::new(&["/plan"], None, 2);
        let one = a.check(&request("/plan", None)).unwrap();
        let two = a.check(&request("/plan", None)).unwrap();
        assert!(one.is_some() && two.is_some());
        let refused = a.check(&request("/plan", None)).unwrap_err();
        assert_eq!(refused.status.as_u16(), 503);
        assert_eq!(
            a.in_flight.count.load(Ordering::Acquire),
            2,
            "a refusal takes no slot"
        );
        drop(one);
        assert!(a.check(&request("/plan", None)).unwrap().is_some());
        // Open routes take no slot, even when all are taken.
        assert!(a.check(&request("/healthz", None)).unwrap().is_none());
    }

    #[test]
    fn the_token_is_checked_before_a_slot_is_taken() {
        let a = Admission::new(&["/plan"], Some("s3cret"), 1);
        for auth in [
            None,
            Some("Bearer nope"),
            Some("s3cret"),
            Some("Basic s3cret"),
        ] {
            let e = a.check(&request("/plan", auth)).unwrap_err();
            assert_eq!(e.status.as_u16(), 401, "{auth:?}");
        }
        assert_eq!(a.in_flight.count.load(Ordering::Acquire), 0);
        assert!(a
            .check(&request("/plan", Some("Bearer s3cret")))
            .unwrap()
            .is_some());
        assert!(a.check(&request("/healthz", None)).unwrap().is_none());
    }
}

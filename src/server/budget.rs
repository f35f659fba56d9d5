//! Budgets of what large requests hold in memory at once: the point-samples (samples ×
//! points) of the requests computed on the blocking pool (`AppState::large_work`), and
//! the bytes of the large request bodies being read (`AppState::large_bodies`, taken by
//! the JSON extractor in `api/errors.rs`). Each is a [`Budget`]: a semaphore of units.
//!
//! A request over `api/handlers.rs`'s threshold (20,000 point-samples) is planned and
//! written on the blocking pool, and its answer is held in memory whole: the largest the
//! default `--max-output` allows (100 points × 10,000 samples) is an 80 MB JSON body, and
//! the server peaks at 113 MiB answering it. Without a budget, the concurrency limit
//! (256) let as many run at once: 2 at once peaked at 210 MiB, 4 at 349 MiB
//! (`bench/README.md`). With a budget of `--max-output` point-samples, the large requests
//! beyond it wait their turn, first come first served, within the request timeout (a
//! request dropped by its timeout leaves the queue): 4 at once peaked at 144 MiB.
//!
//! A request's share is held until its answer has been handed to the socket, not only
//! until it is rendered: a client that reads a large answer slowly keeps it in memory all
//! that time, so it keeps its share too ([`Budget::hold`]).

use std::pin::Pin;
use std::sync::Arc;
use std::task::{ready, Context, Poll};

use axum::body::Body;
use axum::response::Response;
use bytes::Bytes;
use hyper::body::{Body as HttpBody, Frame, SizeHint};
use pin_project_lite::pin_project;
use tokio::sync::{AcquireError, OwnedSemaphorePermit, Semaphore};

/// The pieces a held body is handed to hyper in: hyper asks for the next piece only when
/// it has written most of the last, so the body, and its share, lives until the answer's
/// end is on its way.
const PIECE: usize = 256 * 1024;

/// Units (point-samples, or bytes) that the large requests in flight may hold at once.
#[derive(Clone)]
pub struct Budget {
    semaphore: Arc<Semaphore>,
    total: u32,
}

impl Budget {
    /// A budget of `total` units (at least 1, at most `u32::MAX`).
    pub fn new(total: usize) -> Self {
        let total = u32::try_from(total).unwrap_or(u32::MAX).max(1);
        Self {
            semaphore: Arc::new(Semaphore::new(total as usize)),
            total,
        }
    }

    /// Wait until `work` units fit in the budget, and hold them until the permit is
    /// dropped. Work larger than the whole budget waits for the whole budget, so that no
    /// request waits for ever: /feature-trajectories then refuses it (over
    /// `--max-output`), a /validate that large runs alone, and so is a body larger than
    /// `--body-budget-bytes` read alone.
    pub async fn reserve(&self, work: usize) -> Result<OwnedSemaphorePermit, AcquireError> {
        let wanted = u32::try_from(work).unwrap_or(u32::MAX).min(self.total);
        self.semaphore.clone().acquire_many_owned(wanted).await
    }

    /// `response`, whose body keeps `permit` until hyper has taken its last piece.
    pub fn hold(response: Response, permit: OwnedSemaphorePermit) -> Response {
        response.map(|body| {
            Body::new(Held {
                body,
                rest: Bytes::new(),
                permit: Some(permit),
            })
        })
    }
}

pin_project! {
    /// A response body handed on in pieces of at most [`PIECE`] bytes, with the work
    /// budget's permit it releases at its end (or when dropped).
    struct Held {
        #[pin]
        body: Body,
        rest: Bytes,
        permit: Option<OwnedSemaphorePermit>,
    }
}

impl HttpBody for Held {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let mut this = self.project();
        loop {
            if !this.rest.is_empty() {
                let piece = this.rest.split_to(this.rest.len().min(PIECE));
                return Poll::Ready(Some(Ok(Frame::data(piece))));
            }
            match ready!(this.body.as_mut().poll_frame(cx)) {
                Some(Ok(frame)) => match frame.into_data() {
                    Ok(data) => *this.rest = data,
                    Err(frame) => return Poll::Ready(Some(Ok(frame))),
                },
                Some(Err(e)) => return Poll::Ready(Some(Err(e))),
                None => {
                    this.permit.take();
                    return Poll::Ready(None);
                }
            }
        }
    }

    fn is_end_stream(&self) -> bool {
        self.rest.is_empty() && self.body.is_end_stream()
    }

    /// The inner body's hint plus what is left of its current frame: exact when the
    /// inner one is, so that hyper still sends a `Content-Length`.
    fn size_hint(&self) -> SizeHint {
        let inner = self.body.size_hint();
        let rest = self.rest.len() as u64;
        let mut hint = SizeHint::new();
        hint.set_lower(inner.lower() + rest);
        if let Some(upper) = inner.upper() {
            hint.set_upper(upper + rest);
        }
        hint
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use http_body_util::BodyExt;
    use std::time::Duration;

    #[tokio::test]
    async fn a_held_body_is_the_same_bytes_and_keeps_its_share_to_its_end() {
        let budget = Budget::new(10);
        let text: Vec<u8> = (0..3 * PIECE + 17).map(|i| (i % 251) as u8).collect();
        let permit = budget.reserve(10).await.unwrap();
        let held = Budget::hold(Response::new(Body::from(text.clone())), permit);
        let mut body = held.into_body();
        assert_eq!(
            body.size_hint().exact(),
            Some(text.len() as u64),
            "exact, for Content-Length"
        );
        let mut got = Vec::new();
        let mut pieces = 0;
        while let Some(frame) = body.frame().await {
            let data = frame.unwrap().into_data().unwrap();
            assert!(data.len() <= PIECE);
            got.extend_from_slice(&data);
            pieces += 1;
            if got.len() < text.len() {
                assert_eq!(
                    budget.semaphore.available_permits(),
                    0,
                    "held while pieces remain"
                );
            }
        }
        assert_eq!(got, text);
        assert_eq!(pieces, 4);
        assert_eq!(
            budget.semaphore.available_permits(),
            10,
            "released at the end"
        );
        // Dropped before its end (the client went away): released too.
        let permit = budget.reserve(10).await.unwrap();
        drop(Budget::hold(Response::new(Body::from(text)), permit));
        assert_eq!(budget.semaphore.available_permits(), 10);
    }

    #[tokio::test]
    async fn work_waits_its_turn_and_none_waits_for_ever() {
        let budget = Budget::new(100);
        let first = budget.reserve(60).await.unwrap();
        // 60 + 50 > 100: the second waits until the first is done.
        let second = budget.reserve(50);
        tokio::pin!(second);
        assert!(
            tokio::time::timeout(Duration::from_millis(20), &mut second)
                .await
                .is_err(),
            "must wait while the first holds 60 of 100"
        );
        drop(first);
        let second = second.await.unwrap();
        drop(second);
        // More than the whole budget: waits for the whole budget, not for ever.
        let huge = tokio::time::timeout(Duration::from_secs(1), budget.reserve(usize::MAX))
            .await
            .expect("work beyond the budget gets the whole budget");
        drop(huge);
        // A budget of 0 is one of 1.
        let none = Budget::new(0);
        assert!(
            tokio::time::timeout(Duration::from_secs(1), none.reserve(5))
                .await
                .is_ok()
        );
    }
}

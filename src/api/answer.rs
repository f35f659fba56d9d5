//! An answer written in the representation negotiated: the [`Answer`] trait every
//! planning answer implements, the responses of each representation, and where the
//! work runs ([`compute`]).

use axum::body::Body;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::admission::Ticket;
use super::encode::{write_cbor, Compact, Syntax, Written};
use super::errors::{bare_status, ApiError};
use super::negotiate::Representation;
use super::picture::MAX_PICTURE_POINT_SAMPLES;
use super::stream::{Rows, Spliced};

fn with_type(body: Vec<u8>, media: &'static str) -> Response {
    with_body_type(Body::from(body), media)
}

fn with_body_type(body: Body, media: &'static str) -> Response {
    let mut r = (StatusCode::OK, body).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    r
}

/// Serialize straight to bytes (no intermediate `serde_json::Value`).
pub fn json<T: Serialize>(body: &T) -> Response {
    json_sized(body, 1024)
}

/// [`json`] into a buffer of `capacity` bytes, so that a large response is written
/// once instead of being reallocated and copied each time the buffer doubles.
pub fn json_sized<T: Serialize>(body: &T, capacity: usize) -> Response {
    let mut bytes = Vec::with_capacity(capacity);
    match body.serialize(&mut serde_json::Serializer::with_formatter(
        &mut bytes, Compact,
    )) {
        Ok(()) => with_type(bytes, "application/json"),
        Err(e) => ApiError::field("body", format!("the response could not be serialized: {e}"))
            .into_response(),
    }
}

/// A spliced answer (`api/stream.rs`) as a body written piece by piece as the socket
/// takes it.
pub fn streamed<F>(syntax: Syntax, answer: Spliced<F>) -> Response
where
    F: FnMut(usize, usize, &mut Vec<u8>) -> Written + Send + 'static,
{
    with_body_type(answer.into_body(), syntax_media(syntax))
}

/// An answer already written in `syntax`.
pub fn answer_bytes(syntax: Syntax, bytes: Vec<u8>) -> Response {
    with_type(bytes, syntax_media(syntax))
}

fn syntax_media(syntax: Syntax) -> &'static str {
    match syntax {
        Syntax::Json => Representation::Json.media(),
        Syntax::Cbor => Representation::Cbor.media(),
    }
}

/// A whole answer in JSON or CBOR (/validate), 422 naming `field` when a number of it
/// would not be finite.
pub fn whole<T: Serialize>(syntax: Syntax, body: &T, field: &str) -> Result<Response, ApiError> {
    match syntax {
        Syntax::Json => Ok(json(body)),
        Syntax::Cbor => {
            let mut bytes = Vec::with_capacity(1024);
            if write_cbor(&mut bytes, body).non_finite {
                return Err(ApiError::field(
                    field,
                    "the answer leaves the range of finite numbers for this input",
                ));
            }
            Ok(answer_bytes(Syntax::Cbor, bytes))
        }
    }
}

const CSV: &str = "text/csv; charset=utf-8";

/// A whole table.
pub fn table(csv: String) -> Response {
    with_type(csv.into_bytes(), CSV)
}

/// A table written piece by piece as the socket takes it.
pub fn streamed_table<F>(rows: Rows<F>) -> Response
where
    F: FnMut(usize, &mut String) + Send + 'static,
{
    with_body_type(rows.into_body(), CSV)
}

/// A picture is drawn whole, so it has a size cap instead of being streamed.
fn picture_fits(point_samples: usize) -> Result<(), ApiError> {
    if point_samples > MAX_PICTURE_POINT_SAMPLES {
        return Err(ApiError::field(
            "samples",
            format!(
                "a picture draws at most {} point-samples (samples × points), this one would \
                 draw {point_samples}: ask for fewer samples, or for JSON, CBOR or CSV",
                MAX_PICTURE_POINT_SAMPLES
            ),
        ));
    }
    Ok(())
}

/// A planning answer that can be written in every representation it offers.
pub trait Answer: Sized {
    /// JSON or CBOR: whole, in one buffer checked as it is written, or `streamed` piece by
    /// piece once every sample has been checked.
    fn data(self, syntax: Syntax, streamed: bool) -> Result<Response, ApiError>;
    /// The CSV table: whole, or `streamed` row by row once every sample has been checked.
    fn table(self, streamed: bool) -> Result<Response, ApiError>;
    /// The point-samples its picture draws.
    fn point_samples(&self) -> usize;
    /// The SVG picture, drawn whole.
    fn picture(&self) -> Result<String, ApiError>;
}

/// `answer` in the representation `repr`, `streamed` when it is large.
pub fn respond(
    repr: Representation,
    answer: impl Answer,
    streamed: bool,
) -> Result<Response, ApiError> {
    match repr {
        Representation::Json => answer.data(Syntax::Json, streamed),
        Representation::Cbor => answer.data(Syntax::Cbor, streamed),
        Representation::Csv => answer.table(streamed),
        Representation::Svg => {
            picture_fits(answer.point_samples())?;
            Ok(with_type(answer.picture()?.into_bytes(), "image/svg+xml"))
        }
    }
}

/// Answers expected larger than this are computed off the async workers and written
/// piece by piece (`api/stream.rs`); smaller ones inline, whole. (Writing 1 MiB of JSON
/// takes about 3 ms; a client that does not read holds at most this much.)
pub const LARGE_ANSWER_BYTES: usize = 1 << 20;

/// Run `f` inline when it is small, on the blocking pool when it is `large`, so that a
/// long computation never holds up the async workers (and with them `/healthz`). `f`
/// stops by itself at the request's deadline (the core's `Deadline`); `ticket`, its
/// admission, goes with it and is given back when it ends, even after the timeout has
/// answered.
pub async fn compute<T: Send + 'static>(
    large: bool,
    ticket: Ticket,
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    if !large {
        return f();
    }
    let work = move || {
        let result = f();
        drop(ticket);
        result
    };
    match tokio::task::spawn_blocking(work).await {
        Ok(result) => result,
        Err(e) if e.is_panic() => {
            tracing::error!("a request panicked on the blocking pool: {e}");
            Err(bare_status(StatusCode::INTERNAL_SERVER_ERROR))
        }
        // Cancelled: the runtime is shutting down.
        Err(_) => Err(ApiError::overloaded(1)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::admission::Admission;
    use std::time::Duration;

    #[tokio::test]
    async fn large_work_that_panics_is_a_500() {
        let ticket = Admission::new(1, 1 << 20).admit().unwrap();
        let panicked = compute(true, ticket, || -> Result<(), ApiError> {
            panic!("a bug in the core")
        })
        .await;
        assert_eq!(
            panicked.unwrap_err().status,
            StatusCode::INTERNAL_SERVER_ERROR
        );
    }

    #[tokio::test]
    async fn the_admission_is_held_until_the_work_ends_not_until_the_answer() {
        let admission = Admission::new(1, 1 << 20);
        let (release, wait) = std::sync::mpsc::channel::<()>();
        let work = compute(true, admission.admit().unwrap(), move || {
            let _ = wait.recv();
            Ok(())
        });
        // The answer is given up, as the timeout layer gives it up.
        let given_up = tokio::time::timeout(Duration::from_millis(50), work).await;
        assert!(given_up.is_err());
        assert_eq!(
            admission.admit().unwrap_err().status,
            503,
            "the work goes on"
        );
        release.send(()).unwrap();
        for _ in 0..200 {
            if admission.admit().is_ok() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        panic!("the permit was not given back when the work ended");
    }

    #[tokio::test]
    async fn json_writes_negative_zero_as_zero_and_every_other_number_as_serde_json_does() {
        let values = [
            -0.0,
            0.0,
            -2.5e-300,
            1.0 / 3.0,
            -7.0,
            f64::MIN_POSITIVE,
            f64::NAN,
        ];
        let r = json_sized(&values, 16);
        assert_eq!(r.headers()[header::CONTENT_TYPE], "application/json");
        let body = axum::body::to_bytes(r.into_body(), 1 << 16).await.unwrap();
        let plain = serde_json::to_string(&values[1..]).unwrap();
        assert_eq!(
            std::str::from_utf8(&body).unwrap(),
            format!("[0.0,{}", &plain[1..])
        );
        assert!(
            plain.contains("-2.5e-300") && plain.ends_with(",null]"),
            "{plain}"
        );
    }
}

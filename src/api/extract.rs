//! The extractors of the planning handlers: the body, JSON or CBOR, with problem+json
//! for every rejection, and the request's deadline.

use std::sync::Arc;

use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderValue, StatusCode};
use http_body_util::{BodyExt, LengthLimitError};
use serde::de::DeserializeOwned;

use super::admission::Ticket;
use super::errors::{bare_status, ApiError};
use super::state::AppState;
use super::wire::FieldError;
use crate::geometry::deadline::Deadline;
use tokio::sync::OwnedSemaphorePermit;

/// A body extractor, JSON or CBOR by its Content-Type, whose every rejection is
/// problem+json: 415 for another Content-Type or for a Content-Encoding, 413 past the
/// body limit, 503 while the body budget is spent, 400 for malformed JSON or CBOR, 422
/// naming the field for a schema mismatch (wrong type, wrong array length, missing or
/// unknown field).
#[derive(Debug, Clone)]
pub struct ApiBody<T>(pub T);

/// The moment a handler's long work gives up: the request timeout after the handler
/// began (the timeout layer answers 503 then; this stops the work nobody waits for).
#[derive(Debug, Clone, Copy)]
pub struct RequestDeadline(pub Deadline);

impl FromRequestParts<Arc<AppState>> for RequestDeadline {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(
        _: &mut Parts,
        state: &Arc<AppState>,
    ) -> Result<Self, Self::Rejection> {
        Ok(Self(state.deadline_from_now()))
    }
}

/// A planning request's admission ([`Ticket`]), taken before its body is read: 503 with
/// Retry-After when `--concurrency-limit` requests are working already.
#[derive(Debug)]
pub struct Admitted(pub Ticket);

impl FromRequestParts<Arc<AppState>> for Admitted {
    type Rejection = ApiError;

    async fn from_request_parts(_: &mut Parts, state: &Arc<AppState>) -> Result<Self, ApiError> {
        state.admission.admit().map(Self)
    }
}

/// The encodings a body may come in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Json,
    Cbor,
}

/// The encoding a Content-Type names: `application/json` or any `+json`,
/// `application/cbor` or any `+cbor`.
fn encoding(content_type: Option<&HeaderValue>) -> Option<Encoding> {
    let ct = content_type.and_then(|v| v.to_str().ok())?;
    let essence = ct.split(';').next().unwrap_or("").trim();
    let (kind, subtype) = essence.split_once('/').unwrap_or((essence, ""));
    if !kind.eq_ignore_ascii_case("application") {
        return None;
    }
    let ends = |suffix: &str| {
        let tail = subtype.len().saturating_sub(suffix.len());
        subtype.is_char_boundary(tail) && subtype[tail..].eq_ignore_ascii_case(suffix)
    };
    if subtype.eq_ignore_ascii_case("json") || ends("+json") {
        Some(Encoding::Json)
    } else if subtype.eq_ignore_ascii_case("cbor") || ends("+cbor") {
        Some(Encoding::Cbor)
    } else {
        None
    }
}

/// How much of the caller's input a message quotes, at most, in characters.
const QUOTED: usize = 100;

/// `text` with every backquoted part longer than [`QUOTED`] characters cut short (serde
/// quotes the caller's unknown keys and values whole: a 900 KB `motion` would come back
/// twice).
pub(crate) fn shorten(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(4 * QUOTED));
    for (i, part) in text.split('`').enumerate() {
        if i > 0 {
            out.push('`');
        }
        if i % 2 == 1 && part.chars().count() > QUOTED {
            out.extend(part.chars().take(QUOTED));
            out.push('…');
        } else {
            out.push_str(part);
        }
    }
    out
}

/// The field a serde error is about: the path, or the name inside "missing field `x`".
fn field_of(path: &str, message: &str) -> String {
    let field = field_of_whole(path, message);
    if field.chars().count() > QUOTED {
        let mut short: String = field.chars().take(QUOTED).collect();
        short.push('…');
        short
    } else {
        field
    }
}

fn field_of_whole(path: &str, message: &str) -> String {
    let named = ["missing field `", "unknown field `", "duplicate field `"]
        .iter()
        .find_map(|p| {
            message
                .split_once(p)
                .and_then(|(_, rest)| rest.split_once('`'))
                .map(|(f, _)| f.to_string())
        });
    match (path, named) {
        ("." | "", Some(f)) => f,
        ("." | "", None) => "body".to_string(),
        (p, Some(f)) if !message.starts_with("unknown field") => format!("{p}.{f}"),
        (p, _) => p.to_string(),
    }
}

/// Parse a JSON body into `T` with problem+json errors.
///
/// A valid body is parsed once, without path tracking (which allocates a string for
/// every key); only a body that fails is parsed again to name the field at fault.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    match serde_json::from_slice(bytes) {
        Ok(value) => Ok(value),
        Err(_) => parse_json_tracked(bytes),
    }
}

/// [`parse_json`] with the path of every value tracked, for the error message.
fn parse_json_tracked<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = shorten(&inner.to_string());
        // A literal beyond the f64 range (1e400) is a non-finite number: 422, like NaN would be.
        let out_of_range = message.starts_with("number out of range");
        match inner.classify() {
            serde_json::error::Category::Data => schema_mismatch(&path, &message),
            _ if out_of_range => ApiError {
                errors: vec![FieldError {
                    field: field_of(&path, &message),
                    message: "not a finite number".into(),
                }],
                ..ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "non-finite-number",
                    "Non-finite number",
                    format!(
                        "{}: the number is outside the finite range of a double ({message})",
                        field_of(&path, &message)
                    ),
                )
            },
            _ => ApiError::new(
                StatusCode::BAD_REQUEST,
                "malformed-json",
                "Malformed JSON",
                format!("the body is not valid JSON: {message}"),
            ),
        }
    })?;
    de.end().map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "malformed-json",
            "Malformed JSON",
            format!("trailing characters after the JSON value: {e}"),
        )
    })?;
    Ok(value)
}

/// The self-described CBOR tag (RFC 8949 §3.4.6, 55799 = 0xd9f7), which many encoders
/// write first: it says only "this is CBOR", and is taken off before decoding.
const SELF_DESCRIBED: [u8; 3] = [0xd9, 0xd9, 0xf7];

/// Parse a CBOR body into `T`, with the errors a JSON body of the same fault gets: 400
/// for what is not CBOR, 422 naming the field for CBOR of the wrong shape.
pub fn parse_cbor<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let bytes = bytes.strip_prefix(&SELF_DESCRIBED[..]).unwrap_or(bytes);
    let mut de = minicbor_serde::Deserializer::new(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let text = shorten(&inner.to_string());
        // Bytes that are no CBOR (cut short, not UTF-8 where text must be, a stray
        // break or a reserved initial byte) are a malformed body; every other complaint,
        // serde's or the decoder's (a wrong type or length, a missing or unknown field),
        // is about the shape.
        let malformed = ["end of input", "invalid utf-8", "invalid char"]
            .iter()
            .any(|p| text.starts_with(p))
            || ["unexpected type break", "unexpected type 0x"]
                .iter()
                .any(|p| text.contains(p));
        let message = text
            .strip_prefix("decode error: ")
            .unwrap_or(&text)
            .to_string();
        if malformed {
            malformed_cbor(&message)
        } else {
            schema_mismatch(&path, &message)
        }
    })?;
    if de.decoder().position() != bytes.len() {
        return Err(malformed_cbor("bytes after the end of the CBOR item"));
    }
    Ok(value)
}

/// 422 for a body of the wrong shape, naming the field at `path` (or in `message`).
fn schema_mismatch(path: &str, message: &str) -> ApiError {
    let field = field_of(path, message);
    ApiError {
        errors: vec![FieldError {
            field: field.clone(),
            message: message.to_string(),
        }],
        ..ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "schema-mismatch",
            "Body does not match the schema",
            format!("{field}: {message}"),
        )
    }
}

fn malformed_cbor(message: &str) -> ApiError {
    ApiError::new(
        StatusCode::BAD_REQUEST,
        "malformed-cbor",
        "Malformed CBOR",
        format!("the body is not a valid CBOR item: {message}"),
    )
}

/// The content coding of a body, when it is one other than `identity` (RFC 9110 §8.4).
fn content_coding(value: Option<&HeaderValue>) -> Option<String> {
    let value = value?;
    let codings = String::from_utf8_lossy(value.as_bytes());
    codings
        .split(',')
        .map(str::trim)
        .any(|c| !c.is_empty() && !c.eq_ignore_ascii_case("identity"))
        .then(|| codings.trim().to_string())
}

/// Whether reading a body failed on the body limit layer's count.
fn is_length_limit(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cause = Some(e);
    while let Some(c) = cause {
        if c.is::<LengthLimitError>() {
            return true;
        }
        cause = c.source();
    }
    false
}

/// The body's encoding from `Content-Type`, refusing a `Content-Encoding` (415 each).
fn body_encoding(headers: &axum::http::HeaderMap) -> Result<Encoding, ApiError> {
    let Some(encoding) = encoding(headers.get(header::CONTENT_TYPE)) else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            "send the body as JSON with `Content-Type: application/json`, or as CBOR \
             with `Content-Type: application/cbor`",
        ));
    };
    if let Some(coding) = content_coding(headers.get(header::CONTENT_ENCODING)) {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-content-encoding",
            "Unsupported content encoding",
            shorten(&format!(
                "the body is sent with `Content-Encoding: {coding}`; servopath reads \
                 uncompressed bodies only: send it without a content encoding"
            )),
        ));
    }
    Ok(encoding)
}

/// The whole body, holding a share of the body budget for each byte as it arrives (not
/// for the length it declares): the bytes and the share, held until they are parsed.
async fn read_budgeted(
    mut body: axum::body::Body,
    state: &AppState,
) -> Result<(Vec<u8>, Option<OwnedSemaphorePermit>), ApiError> {
    let mut bytes = Vec::new();
    let mut held: Option<OwnedSemaphorePermit> = None;
    while let Some(frame) = body.frame().await {
        let frame = frame.map_err(|e| {
            let inner = e.into_inner();
            if is_length_limit(inner.as_ref()) {
                bare_status(StatusCode::PAYLOAD_TOO_LARGE)
            } else {
                ApiError::new(
                    StatusCode::BAD_REQUEST,
                    "unreadable-body",
                    "Unreadable body",
                    format!("failed to read the request body: {inner}"),
                )
            }
        })?;
        let Ok(data) = frame.into_data() else {
            continue;
        };
        let share = state
            .take_body_bytes(data.len())
            .ok_or_else(|| ApiError::overloaded(1))?;
        match &mut held {
            None => held = Some(share),
            Some(h) => h.merge(share),
        }
        bytes.extend_from_slice(&data);
    }
    Ok((bytes, held))
}

/// Bodies over this size are parsed on the blocking pool.
const LARGE_BODY: usize = 64 * 1024;

impl<T: DeserializeOwned + Send + 'static> FromRequest<Arc<AppState>> for ApiBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        let encoding = body_encoding(req.headers())?;
        let (bytes, held) = read_budgeted(req.into_body(), state).await?;
        let bytes_len = bytes.len();
        let parse = move || {
            let parsed = match encoding {
                // A byte order mark, as some Windows tools write, is no part of the JSON
                // text (RFC 8259 §8.1 lets a parser ignore it).
                Encoding::Json => parse_json(bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes)),
                Encoding::Cbor => parse_cbor(&bytes),
            };
            drop(held);
            parsed.map(ApiBody)
        };
        if bytes_len <= LARGE_BODY {
            return parse();
        }
        // Parsing a large body takes milliseconds: not on an async worker.
        tokio::task::spawn_blocking(parse)
            .await
            .unwrap_or_else(|_| Err(bare_status(StatusCode::INTERNAL_SERVER_ERROR)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_names_come_from_path_or_message() {
        assert_eq!(field_of(".", "missing field `g0` at line 1"), "g0");
        assert_eq!(
            field_of(".", "unknown field `sampels`, expected one of"),
            "sampels"
        );
        assert_eq!(field_of("samples", "invalid type: string"), "samples");
        assert_eq!(
            field_of("points[2]", "missing field `desired`"),
            "points[2].desired"
        );
        assert_eq!(field_of(".", "duplicate field `g0` at line 1"), "g0");
        assert_eq!(
            field_of("robust", "duplicate field `threshold_px`"),
            "robust.threshold_px"
        );
    }

    #[test]
    fn quoted_input_is_cut_short() {
        let long = "x".repeat(900_000);
        let message = format!("unknown variant `{long}`, expected one of `auto`, `rotation`");
        let short = shorten(&message);
        assert!(short.len() < 400, "{}", short.len());
        assert!(
            short.ends_with("…`, expected one of `auto`, `rotation`"),
            "{short}"
        );
        assert_eq!(
            field_of(".", &format!("unknown field `{long}`"))
                .chars()
                .count(),
            101
        );
    }

    #[test]
    fn json_media_types() {
        let is =
            |ct: &str| encoding(Some(&HeaderValue::from_str(ct).unwrap())) == Some(Encoding::Json);
        for yes in [
            "application/json",
            "Application/JSON; charset=utf-8",
            "application/problem+json",
            "application/VND.servopath+JSON",
        ] {
            assert!(is(yes), "{yes}");
        }
        for no in [
            "text/json",
            "application/jsonx",
            "application/json+x",
            "application",
            "json",
            "",
        ] {
            assert!(!is(no), "{no}");
        }
        assert_eq!(encoding(None), None);
        for cbor in [
            "application/cbor",
            "Application/CBOR",
            "application/vnd.x+cbor",
        ] {
            let v = HeaderValue::from_str(cbor).unwrap();
            assert_eq!(encoding(Some(&v)), Some(Encoding::Cbor), "{cbor}");
        }
    }
}

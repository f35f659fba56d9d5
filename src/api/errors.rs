//! Every failure of the HTTP layer as `application/problem+json` (RFC 9457), in one
//! place: core errors, request parsing, limits, auth, overload and axum's own bare
//! error responses.

use axum::body::HttpBody as _;
use axum::extract::{FromRequest, Request};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use http_body_util::{BodyExt, LengthLimitError, Limited};
use serde::de::DeserializeOwned;

use super::types::{FieldError, Problem};
use crate::geometry::GeometryError;
use crate::server::Budget;

/// The problem+json media type.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An error response.
#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    pub slug: &'static str,
    pub title: &'static str,
    pub detail: String,
    pub errors: Vec<FieldError>,
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    pub fn new(
        status: StatusCode,
        slug: &'static str,
        title: &'static str,
        detail: impl Into<String>,
    ) -> Self {
        Self {
            status,
            slug,
            title,
            detail: detail.into(),
            errors: Vec::new(),
            retry_after_s: None,
        }
    }

    /// 422 about one field.
    pub fn field(field: impl Into<String>, message: impl Into<String>) -> Self {
        let (field, message) = (field.into(), message.into());
        Self {
            errors: vec![FieldError {
                field: field.clone(),
                message: message.clone(),
            }],
            ..Self::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid-input",
                "Invalid input",
                format!("{field}: {message}"),
            )
        }
    }

    pub fn unauthorized() -> Self {
        Self::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "Unauthorized",
            "this endpoint needs the header `Authorization: Bearer <token>` with the configured token",
        )
    }

    pub fn overloaded(retry_after_s: u64) -> Self {
        Self {
            retry_after_s: Some(retry_after_s),
            ..Self::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "overloaded",
                "Service overloaded",
                "too many requests in flight: retry after the time in `Retry-After`",
            )
        }
    }

    pub fn not_acceptable(offered: &str) -> Self {
        Self::new(
            StatusCode::NOT_ACCEPTABLE,
            "not-acceptable",
            "Not acceptable",
            format!("the `Accept` header admits none of the media types offered here: {offered}"),
        )
    }

    /// The problem body.
    pub fn problem(&self) -> Problem {
        Problem {
            kind: format!("urn:servopath:problem:{}", self.slug),
            title: self.title.to_string(),
            status: self.status.as_u16(),
            detail: self.detail.clone(),
            errors: self.errors.clone(),
        }
    }
}

impl From<GeometryError> for ApiError {
    fn from(e: GeometryError) -> Self {
        let (slug, title) = match &e {
            GeometryError::Invalid { .. } => ("invalid-input", "Invalid input"),
            GeometryError::Degenerate { .. } => ("degenerate-input", "Degenerate input"),
            GeometryError::Undecidable(_) => ("undecidable-motion", "Motion class undecidable"),
            GeometryError::NeedsIntrinsics(_) => ("needs-intrinsics", "Intrinsics needed"),
        };
        Self {
            errors: vec![FieldError {
                field: e.field().to_string(),
                message: e.message().to_string(),
            }],
            ..Self::new(StatusCode::UNPROCESSABLE_ENTITY, slug, title, e.to_string())
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut response = (self.status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if let Some(s) = self.retry_after_s {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if self.status == StatusCode::UNAUTHORIZED {
            headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

/// A JSON body extractor whose every rejection is problem+json: 415 for another
/// Content-Type or for a Content-Encoding, 413 past the body limit, 400 for malformed
/// JSON, 422 naming the field for a schema mismatch (wrong type, wrong array length,
/// missing or unknown field).
#[derive(Debug, Clone)]
pub struct ApiJson<T>(pub T);

fn is_json(content_type: Option<&HeaderValue>) -> bool {
    let Some(ct) = content_type.and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let essence = ct.split(';').next().unwrap_or("").trim();
    let (kind, subtype) = essence.split_once('/').unwrap_or((essence, ""));
    let tail = subtype.len().saturating_sub(5);
    kind.eq_ignore_ascii_case("application")
        && (subtype.eq_ignore_ascii_case("json")
            || subtype.as_bytes()[tail..].eq_ignore_ascii_case(b"+json"))
}

/// The field a serde error is about: the path, or the name inside "missing field `x`".
fn field_of(path: &str, message: &str) -> String {
    let named = ["missing field `", "unknown field `"].iter().find_map(|p| {
        message
            .split_once(p)
            .and_then(|(_, rest)| rest.split_once('`'))
            .map(|(f, _)| f.to_string())
    });
    match (path, named) {
        ("." | "", Some(f)) => f,
        ("." | "", None) => "body".to_string(),
        (p, Some(f)) if message.starts_with("missing field") => format!("{p}.{f}"),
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
        let message = inner.to_string();
        // A literal beyond the f64 range (1e400) is a non-finite number: 422, like NaN would be.
        let out_of_range = message.starts_with("number out of range");
        match inner.classify() {
            serde_json::error::Category::Data => {
                let field = field_of(&path, &message);
                ApiError {
                    errors: vec![FieldError {
                        field: field.clone(),
                        message: message.clone(),
                    }],
                    ..ApiError::new(
                        StatusCode::UNPROCESSABLE_ENTITY,
                        "schema-mismatch",
                        "Body does not match the schema",
                        format!("{field}: {message}"),
                    )
                }
            }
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

/// The body limit [`ApiJson`] enforces, and the budget its large bodies share, read from
/// the router's state.
///
/// The limit could travel in the request's extensions (axum's `DefaultBodyLimit` layer),
/// but inserting it there allocates once or twice per request (issue 6); the state is
/// already at hand. (servopath's state, `server::Current`, finds the limit in the
/// request's scope, and fails outside one.)
pub trait BodyLimit {
    /// Largest accepted body, in bytes: 413 beyond.
    fn max_body_bytes(&self) -> Result<usize, ApiError>;

    /// The bytes that bodies over [`LARGE_BODY`] may hold at once while they are read
    /// and parsed (none: no budget).
    fn body_budget(&self) -> Result<Option<Budget>, ApiError>;
}

/// Stateless routers (the examples) accept servopath's default limit, with no budget.
impl BodyLimit for () {
    fn max_body_bytes(&self) -> Result<usize, ApiError> {
        Ok(DEFAULT_MAX_BODY_BYTES)
    }

    fn body_budget(&self) -> Result<Option<Budget>, ApiError> {
        Ok(None)
    }
}

/// The default of `--max-body-bytes`: 1 MiB.
pub const DEFAULT_MAX_BODY_BYTES: usize = 1 << 20;

/// Bodies up to this size are read without the body budget: at the default concurrency
/// limit (256) they hold at most 16 MiB at once. (The load test's bodies are 228 to
/// 3,267 bytes.)
pub const LARGE_BODY: usize = 64 * 1024;

/// The default of `--body-budget-bytes`: 64 MiB, 64 bodies of the largest default size.
pub const DEFAULT_BODY_BUDGET_BYTES: usize = 64 << 20;

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: BodyLimit + Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        if !is_json(req.headers().get(header::CONTENT_TYPE)) {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
                "send the body as JSON with `Content-Type: application/json`",
            ));
        }
        if let Some(coding) = content_coding(req.headers().get(header::CONTENT_ENCODING)) {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-content-encoding",
                "Unsupported content encoding",
                format!(
                    "the body is sent with `Content-Encoding: {coding}`; servopath reads \
                     uncompressed bodies only: send it without a content encoding"
                ),
            ));
        }
        let limit = state.max_body_bytes()?;
        let too_large = || {
            ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "body-too-large",
                "Body too large",
                "the body is larger than the configured limit (--max-body-bytes)",
            )
        };
        let declared = req.body().size_hint().exact();
        if declared.is_some_and(|n| n > limit as u64) {
            // Refused before any of it is read, and without waiting for the budget.
            return Err(too_large());
        }
        // A large body waits for its share of the body budget, and holds it while it is
        // read and parsed: a body is held whole, and 256 clients sending 1 MiB each at
        // once, slowly, peaked the server at 264 MiB without the budget, 74 MiB with it
        // (bench/README.md). A body of unknown length (chunked) counts as the largest
        // accepted.
        let expected = declared.map_or(limit, |n| usize::try_from(n).unwrap_or(limit));
        let budget = if expected > LARGE_BODY {
            state.body_budget()?
        } else {
            None
        };
        let _share = match budget {
            Some(budget) => Some(
                budget
                    .reserve(expected)
                    .await
                    .map_err(|_| ApiError::overloaded(1))?,
            ),
            None => None,
        };
        let limited = Limited::new(req.into_body(), limit);
        let bytes = match limited.collect().await {
            Ok(body) => body.to_bytes(),
            Err(e) if e.is::<LengthLimitError>() => return Err(too_large()),
            Err(e) => {
                return Err(ApiError::new(
                    StatusCode::BAD_REQUEST,
                    "unreadable-body",
                    "Unreadable body",
                    format!("failed to read the request body: {e}"),
                ))
            }
        };
        // A byte order mark, as some Windows tools write, is no part of the JSON text
        // (RFC 8259 §8.1 lets a parser ignore it).
        let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
        parse_json(text).map(ApiJson)
    }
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

/// A generic problem for a bare error status produced outside the handlers (unknown
/// route, wrong method, timeout) and for a caught panic (`server/observe.rs`).
pub fn bare_status(status: StatusCode) -> ApiError {
    match status {
        StatusCode::NOT_FOUND => ApiError::new(
            status,
            "not-found",
            "Not found",
            "no such route: see /docs or /openapi.json",
        ),
        StatusCode::METHOD_NOT_ALLOWED => ApiError::new(
            status,
            "method-not-allowed",
            "Method not allowed",
            "this route does not take that method",
        ),
        StatusCode::SERVICE_UNAVAILABLE => ApiError {
            retry_after_s: Some(1),
            ..ApiError::new(
                status,
                "timeout",
                "Request timed out",
                "the request took longer than the configured timeout",
            )
        },
        StatusCode::PAYLOAD_TOO_LARGE => ApiError::new(
            status,
            "body-too-large",
            "Body too large",
            "the body is larger than the configured limit (--max-body-bytes)",
        ),
        s => ApiError::new(
            s,
            "error",
            "Error",
            s.canonical_reason().unwrap_or("error").to_string(),
        ),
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
    }

    #[test]
    fn json_media_types() {
        let is = |ct: &str| is_json(Some(&HeaderValue::from_str(ct).unwrap()));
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
        assert!(!is_json(None));
    }
}

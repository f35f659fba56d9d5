//! Every failure of the HTTP layer as `application/problem+json` (RFC 9457), in one
//! place: core errors, request parsing, limits, auth, overload and axum's own bare
//! error responses.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

use super::wire::{FieldError, Problem};
use crate::geometry::error::GeometryError;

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
        if e == GeometryError::DeadlinePassed {
            return bare_status(StatusCode::SERVICE_UNAVAILABLE);
        }
        let (slug, title) = match &e {
            GeometryError::Invalid { .. } => ("invalid-input", "Invalid input"),
            GeometryError::Degenerate { .. } => ("degenerate-input", "Degenerate input"),
            GeometryError::Undecidable(_) => ("undecidable-motion", "Motion class undecidable"),
            GeometryError::NeedsIntrinsics(_) => ("needs-intrinsics", "Intrinsics needed"),
            GeometryError::DeadlinePassed => ("timeout", "Request timed out"),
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

/// A generic problem for a bare error status produced outside the handlers (unknown
/// route, wrong method, timeout, body limit) and for a caught panic.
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
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE => ApiError::new(
            status,
            "head-too-large",
            "Request head too large",
            "the request line and headers together are larger than 16 KiB: send fewer or shorter headers",
        ),
        StatusCode::INTERNAL_SERVER_ERROR => ApiError::new(
            status,
            "internal",
            "Internal server error",
            "the server failed while answering this request; it has been logged",
        ),
        s => ApiError::new(
            s,
            "error",
            "Error",
            s.canonical_reason().unwrap_or("error").to_string(),
        ),
    }
}

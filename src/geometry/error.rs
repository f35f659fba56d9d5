//! The one error type of the geometry core.

use thiserror::Error;

/// Everything the core can refuse. Each variant names the input field at fault so that
/// the HTTP layer can say which field to fix; the message says how.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// A value that is not acceptable as given (non-finite, out of range, wrong shape).
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// Input that is well formed but geometrically degenerate (singular, collinear, …).
    #[error("{field}: {message}")]
    Degenerate { field: String, message: String },
    /// `motion = auto` could not tell the class of G0 apart without intrinsics.
    #[error("motion: {0}")]
    Undecidable(String),
    /// The requested computation needs the intrinsics `k`.
    #[error("k: {0}")]
    NeedsIntrinsics(String),
    /// The caller's deadline passed before the computation ended.
    #[error("the computation did not end before the request's deadline")]
    DeadlinePassed,
}

impl GeometryError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn degenerate(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Degenerate {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The request field the error is about.
    pub fn field(&self) -> &str {
        match self {
            Self::Invalid { field, .. } | Self::Degenerate { field, .. } => field,
            Self::Undecidable(_) => "motion",
            Self::NeedsIntrinsics(_) => "k",
            Self::DeadlinePassed => "",
        }
    }

    /// The message without the field prefix.
    pub fn message(&self) -> &str {
        match self {
            Self::Invalid { message, .. } | Self::Degenerate { message, .. } => message,
            Self::Undecidable(m) | Self::NeedsIntrinsics(m) => m,
            Self::DeadlinePassed => "the computation did not end before the request's deadline",
        }
    }
}

pub type Result<T> = std::result::Result<T, GeometryError>;

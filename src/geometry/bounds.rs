//! What one request may ask of the core: the limits the server is configured with, and
//! the finiteness every plan is held to.

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::Vec3;

/// The per-request limits the core enforces (the server's `--max-*` flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bounds {
    /// Samples per request.
    pub max_samples: usize,
    /// Samples × points per request.
    pub max_output: usize,
    /// Reference calibrations per /validate request.
    pub max_references: usize,
}

/// `Ok` when `ok`, else the error that names `field`, the input the plan came from, as
/// too close to degenerate: no answer carries a NaN or an infinity.
pub fn finite_or(ok: bool, field: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(GeometryError::invalid(
            field,
            format!(
                "the plan leaves the range of finite numbers for this input \
                 (`{field}` is too close to degenerate)"
            ),
        ))
    }
}

/// A request's 3-vector, every entry finite.
pub fn vector(v: [f64; 3], field: &str) -> Result<Vec3> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vec3::from(v))
    } else {
        Err(GeometryError::invalid(
            field,
            "every entry must be a finite number",
        ))
    }
}

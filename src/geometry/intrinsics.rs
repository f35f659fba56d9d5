//! The camera's intrinsic parameters K, checked.

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{all_finite, Mat3};

/// The largest magnitude of an entry of K, in pixels.
pub const MAX_PIXELS: f64 = 1e8;

/// The smallest focal length, in pixels.
pub const MIN_FOCAL: f64 = 1e-6;

/// Camera intrinsics K: upper triangular, last row (0, 0, 1), fx > 0, fy > 0, finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    k: Mat3,
    k_inv: Mat3,
}

impl Intrinsics {
    /// Validate `k` (the field is named `field` in errors).
    pub fn new(k: Mat3, field: &str) -> Result<Self> {
        if !all_finite(&k) {
            return Err(GeometryError::invalid(
                field,
                "every entry must be a finite number",
            ));
        }
        if k[(1, 0)] != 0.0 || k[(2, 0)] != 0.0 || k[(2, 1)] != 0.0 {
            return Err(GeometryError::invalid(
                field,
                "must be upper triangular (zeros below the diagonal)",
            ));
        }
        if k[(2, 2)] != 1.0 {
            return Err(GeometryError::invalid(
                field,
                "the last row must be [0, 0, 1]",
            ));
        }
        if !(k[(0, 0)] > 0.0 && k[(1, 1)] > 0.0) {
            return Err(GeometryError::invalid(
                field,
                "the focal lengths fx = k[0][0] and fy = k[1][1] must be > 0",
            ));
        }
        // Beyond these no camera lies, and the plan's arithmetic would leave the range
        // of a double and be blamed on G0.
        let pixels = [k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(1, 1)], k[(1, 2)]];
        if pixels.iter().any(|v| v.abs() > MAX_PIXELS) || k[(0, 0)].min(k[(1, 1)]) < MIN_FOCAL {
            return Err(GeometryError::invalid(
                field,
                format!(
                    "focal lengths, skew and principal point are in pixels: each must lie \
                     within ±{MAX_PIXELS:e} px, and fx, fy at least {MIN_FOCAL:e} px"
                ),
            ));
        }
        let k_inv = k
            .try_inverse()
            .filter(all_finite)
            .ok_or_else(|| GeometryError::invalid(field, "is not invertible in floating point"))?;
        Ok(Self { k, k_inv })
    }

    pub fn matrix(&self) -> &Mat3 {
        &self.k
    }

    pub fn inverse(&self) -> &Mat3 {
        &self.k_inv
    }

    /// (u0, v0).
    pub fn principal_point(&self) -> (f64, f64) {
        (self.k[(0, 2)], self.k[(1, 2)])
    }

    /// K̂ with fx, fy scaled and the principal point moved (used by sensitivity checks).
    pub fn perturbed(&self, fx_scale: f64, fy_scale: f64, du: f64, dv: f64) -> Result<Self> {
        let mut k = self.k;
        k[(0, 0)] *= fx_scale;
        k[(0, 1)] *= fx_scale;
        k[(1, 1)] *= fy_scale;
        k[(0, 2)] += du;
        k[(1, 2)] += dv;
        Self::new(k, "references")
    }
}

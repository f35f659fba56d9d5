//! The geometry core: plain Rust on nalgebra, no HTTP, no serde, no I/O.
//!
//! Conventions are those of `docs/MATH.md`: F* is the desired camera frame,
//! a point X* of F* has coordinates X = R X* + b in the current frame F, the reference
//! plane is n*ᵀX* = d*, the Euclidean homography is H = R + (b/d*) n*ᵀ and the pixel
//! collineation G = K H K⁻¹ maps desired-image pixels to current-image pixels.

pub mod collineation;
pub mod coplanarity;
pub mod deadline;
pub mod decomposition;
pub mod error;
pub mod estimation;
pub mod features;
pub mod in_view;
pub mod paper;
pub mod rotation;
pub mod sensitivity;
pub mod speed;
pub mod uncertainty;
pub mod warning;

pub use collineation::{
    classify, CameraPose, CollineationPath, InitialCollineation, Intrinsics, Motion, MotionRequest,
    PathSample, SelectionHints, Times,
};
pub use deadline::Deadline;
pub use decomposition::{Candidate, Decomposition, SelectionReason};
pub use error::GeometryError;
pub use warning::{Undetermined, Warning};

/// Scalar type of the core.
pub type Real = f64;
/// 3 × 3 matrix of the core.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// 3-vector of the core.
pub type Vec3 = nalgebra::Vector3<f64>;

/// How many points the per-point working arrays of the estimation hold without the heap.
///
/// A request's points are copied a few times while G0 and βᵢ are computed (normalized,
/// made homogeneous, sorted to find duplicates). Up to this many points those copies
/// live on the stack; past it they spill to the heap, where they cost nothing next to
/// the response they go with.
pub const INLINE_POINTS: usize = 64;

/// A per-point working array: on the stack up to [`INLINE_POINTS`] entries.
pub type PointArray<T> = smallvec::SmallVec<[T; INLINE_POINTS]>;

/// The optimal timing law of the paper, q(t) = 3t² − 2t³ (eq. (15) and its proof).
#[inline]
pub fn timing_q(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// dq/dt = 6t(1 − t).
#[inline]
pub fn timing_q_dot(t: f64) -> f64 {
    6.0 * t * (1.0 - t)
}

/// True when every entry of the matrix is finite.
pub fn all_finite(m: &Mat3) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Frobenius-norm relative distance ‖a − b‖ / max(‖b‖, tiny).
pub fn relative_distance(a: &Mat3, b: &Mat3) -> f64 {
    (a - b).norm() / b.norm().max(f64::MIN_POSITIVE)
}

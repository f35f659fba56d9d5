//! The geometry core: plain Rust on nalgebra, no HTTP, no serde, no I/O.
//!
//! Conventions are those of `docs/MATH.md`: F* is the desired camera frame,
//! a point X* of F* has coordinates X = R X* + b in the current frame F, the reference
//! plane is n*ᵀX* = d*, the Euclidean homography is H = R + (b/d*) n*ᵀ and the pixel
//! collineation G = K H K⁻¹ maps desired-image pixels to current-image pixels.

pub mod deadline;
pub mod error;
pub mod estimation;
pub mod features;
pub mod in_view;
pub mod intrinsics;
pub mod path;
pub mod sensitivity;
pub mod times;
pub mod warning;

pub use deadline::Deadline;
pub use error::GeometryError;
pub use intrinsics::Intrinsics;
pub use path::collineation::{
    classify, CameraPose, CollineationPath, InitialCollineation, Motion, MotionRequest, PathSample,
    SelectionHints,
};
pub use path::decomposition::{Candidate, Decomposition, SelectionReason};
pub use times::{timing_q, timing_q_dot, Times};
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

/// True when every entry of the matrix is finite.
pub fn all_finite(m: &Mat3) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Frobenius-norm relative distance ‖a − b‖ / max(‖b‖, tiny).
pub fn relative_distance(a: &Mat3, b: &Mat3) -> f64 {
    (a - b).norm() / b.norm().max(f64::MIN_POSITIVE)
}

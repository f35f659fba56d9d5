//! The core's numeric types and the small helpers every topic uses.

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

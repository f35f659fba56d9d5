//! The geometry core: plain Rust on nalgebra, no HTTP, no serde, no I/O.
//!
//! Conventions are those of `docs/MATH.md`: F* is the desired camera frame,
//! a point X* of F* has coordinates X = R X* + b in the current frame F, the reference
//! plane is n*ᵀX* = d*, the Euclidean homography is H = R + (b/d*) n*ᵀ and the pixel
//! collineation G = K H K⁻¹ maps desired-image pixels to current-image pixels.

pub mod bounds;
pub mod deadline;
pub mod error;
pub mod estimation;
pub mod features;
pub mod in_view;
pub mod intrinsics;
pub mod linalg;
pub mod path;
pub mod sensitivity;
pub mod times;
pub mod warning;

pub use deadline::Deadline;
pub use error::GeometryError;
pub use intrinsics::Intrinsics;
pub use linalg::{all_finite, relative_distance, Mat3, PointArray, Real, Vec3, INLINE_POINTS};
pub use path::collineation::{
    classify, CameraPose, CollineationPath, InitialCollineation, Motion, MotionRequest, PathSample,
    SelectionHints,
};
pub use path::decomposition::{Candidate, Decomposition, SelectionReason};
pub use times::{timing_q, timing_q_dot, Times};
pub use warning::{Undetermined, Warning};

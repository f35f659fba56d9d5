//! Feature trajectories in the image (Section 6 of the paper, docs/MATH.md "Features"):
//!
//! hᵢ(t) = G(t) x*ᵢ + βᵢ e(t),  e(t) = (1 − q) e0,  sᵢ*(t) = (hᵢ₁/hᵢ₃, hᵢ₂/hᵢ₃)  (eqs. (24)–(27))
//!
//! with G0, the plane and e0 taken from the request or estimated from matched points,
//! and βᵢ by least squares over all components of (G(0)x*ᵢ + βᵢe0) × x0ᵢ = 0 (docs/MATH.md
//! item 5, in place of eq. (26)).

mod beta;
mod input;
mod lines;
mod matches;
mod pipeline;
mod plan;
mod reference;
pub mod request;
mod sampling;
pub mod uncertainty;

pub use crate::geometry::estimation::{InlierThreshold, RobustReport};
pub use input::{
    check_image_size, FeatureInput, Plane, Source, DEFAULT_COPLANAR_TOLERANCE_PX,
    EPIPOLE_SCALE_RANGE,
};
pub use lines::PlannedLine;
pub use pipeline::plan;
pub use plan::{Feature, FeaturePlan, Visibility};
pub use reference::largest_triangle;
pub use sampling::{SampleBuffers, Trajectories};

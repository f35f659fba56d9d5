//! What the pipeline is given: the matches, what is known of the scene, the options.

use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::lines::LineMatch;
use crate::geometry::estimation::Point;
use crate::geometry::estimation::{InlierThreshold, RobustReport};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::collineation::{MotionRequest, DEFAULT_TOLERANCE};

/// Pixel tolerance under which a homography "fits every point" (coplanar target) when the
/// data are too few for the test (fewer than [`coplanarity::MIN_POINTS`](crate::geometry::estimation::coplanarity::MIN_POINTS)).
pub const DEFAULT_COPLANAR_TOLERANCE_PX: f64 = 1.0;

/// The largest entry of a given epipole must lie in this range (any scale is the same
/// point; beyond it the squares that give β leave the range of a double).
pub const EPIPOLE_SCALE_RANGE: std::ops::RangeInclusive<f64> = 1e-100..=1e100;

/// Where a quantity came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Given,
    Estimated,
    Decomposition,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Given => "given",
            Self::Estimated => "estimated",
            Self::Decomposition => "decomposition",
        }
    }
}

/// The reference plane Π.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// G0 was given: its plane.
    Given,
    /// One homography fits every (inlier) point.
    Coplanar,
    /// A virtual plane through three of the points.
    Virtual([usize; 3]),
}

impl Plane {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Given => "given",
            Self::Coplanar => "coplanar",
            Self::Virtual(_) => "virtual",
        }
    }
}

/// What the pipeline needs besides the points.
#[derive(Debug, Clone)]
pub struct FeatureInput<'a> {
    /// x0ᵢ, initial image.
    pub initial: &'a [Point],
    /// x*ᵢ, desired image.
    pub desired: &'a [Point],
    /// Matched lines (docs/MATH.md, "Lines"): with the points, at least 4 features.
    pub lines: &'a [LineMatch],
    pub g0: Option<Mat3>,
    pub epipole: Option<Vec3>,
    pub k: Option<&'a Intrinsics>,
    pub motion: MotionRequest,
    pub normal_hint: Option<Vec3>,
    pub tolerance: f64,
    pub plane_points: Option<[usize; 3]>,
    /// Robust estimation (outliers flagged), and its inlier threshold; `None`: every
    /// match is an inlier.
    pub robust: Option<InlierThreshold>,
    /// A pixel tolerance under which one homography "fits every point": the caller's
    /// override of the test of the data ([`coplanarity`](crate::geometry::estimation::coplanarity)), `None` to let the data decide.
    pub coplanar_tolerance_px: Option<f64>,
    /// The image noise of the matches, σ px in each coordinate (the tracker's), when the
    /// caller knows it: plane-or-not is then the χ² test at σ at every n ≥ 5, and robust
    /// estimation's thresholds come from it ([`coplanarity`](crate::geometry::estimation::coplanarity)).
    pub noise_px: Option<f64>,
    /// The inliers decided already, and what robust estimation used for them: the
    /// replans of [`uncertainty`](super::uncertainty) hold the first plan's, so that the
    /// noise model and MSAC run once per request, not once per replan.
    pub held_inliers: Option<(&'a [bool], Option<RobustReport>)>,
    /// When the robust loops and the stages give up ([`GeometryError::DeadlinePassed`]).
    pub deadline: Deadline,
}

impl<'a> FeatureInput<'a> {
    /// The matches alone, everything else as a request that gives only `points` has it:
    /// no lines, G0, epipole or K, `motion` auto, the default tolerance, no robust
    /// estimation, no deadline. Set the rest with struct update syntax.
    pub fn of_matches(initial: &'a [Point], desired: &'a [Point]) -> Self {
        Self {
            initial,
            desired,
            lines: &[],
            g0: None,
            epipole: None,
            k: None,
            motion: MotionRequest::Auto,
            normal_hint: None,
            tolerance: DEFAULT_TOLERANCE,
            plane_points: None,
            robust: None,
            coplanar_tolerance_px: None,
            noise_px: None,
            held_inliers: None,
            deadline: Deadline::NONE,
        }
    }
}

/// Validate an image size.
pub fn check_image_size(size: [f64; 2]) -> Result<[f64; 2]> {
    if size.iter().all(|v| v.is_finite() && *v > 0.0) {
        Ok(size)
    } else {
        Err(GeometryError::invalid(
            "image_size",
            "width and height must be numbers > 0",
        ))
    }
}

//! What the pipeline gives: the planned features, ready to be sampled.

use super::input::{Plane, Source};
use crate::geometry::estimation::coplanarity::PlaneEvidence;
use crate::geometry::estimation::RobustReport;
use crate::geometry::in_view::{CameraPath, Imaging};
use crate::geometry::linalg::{PointArray, Vec3};
use crate::geometry::path::collineation::CollineationPath;
use crate::geometry::warning::Warning;

/// The planned features, ready to be sampled.
#[derive(Debug, Clone)]
pub struct FeaturePlan {
    pub path: CollineationPath,
    pub g0_source: Source,
    pub plane: Plane,
    /// e0 as used by the trajectories (any scale; βᵢ carries the rest), none for rotation.
    pub epipole: Option<Vec3>,
    pub epipole_source: Option<Source>,
    pub beta: Vec<f64>,
    pub residual_px: Vec<f64>,
    pub inliers: Vec<bool>,
    /// What the data said about the plane, when they decided it.
    pub plane_evidence: Option<PlaneEvidence>,
    /// What robust estimation used, when it was asked for.
    pub robust: Option<RobustReport>,
    /// The pipeline's warnings (the path's are [`CollineationPath::warnings`]).
    pub warnings: Vec<Warning>,
    pub(super) desired_h: PointArray<Vec3>,
    /// The matches the estimation used: the inliers less the merged duplicates.
    pub(super) estimated: Vec<bool>,
    /// The path that keeps the target in view, when it had to differ from the optimal one
    /// ([`FeaturePlan::keep_in_view`]): the samples are then those of this path.
    pub(super) constrained: Option<Box<(Imaging, CameraPath)>>,
}

/// Whether the points stay in the image.
#[derive(Debug, Clone, PartialEq)]
pub struct Visibility {
    pub inside: bool,
    pub min_margin_px: f64,
    /// (point, first sample time at which it is outside).
    pub exits: Vec<(usize, f64)>,
}

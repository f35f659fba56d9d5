//! What the pipeline gives: the planned features, ready to be sampled.

use super::input::{Plane, Source};
use super::lines::PlannedLine;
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
    /// βᵢ of every point, then of the two desired points of every line (as `lines`).
    pub beta: Vec<f64>,
    pub residual_px: Vec<f64>,
    pub inliers: Vec<bool>,
    /// The lines (docs/MATH.md, "Lines").
    pub lines: Vec<PlannedLine>,
    /// What the data said about the plane, when they decided it.
    pub plane_evidence: Option<PlaneEvidence>,
    /// What robust estimation used, when it was asked for.
    pub robust: Option<RobustReport>,
    /// The pipeline's warnings (the path's are [`CollineationPath::warnings`]).
    pub warnings: Vec<Warning>,
    /// The number of points (the rest of `desired_h` are the lines' points).
    pub(super) point_count: usize,
    /// x*ᵢ of the points, then the two desired points of every line.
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
    /// (feature, first sample time at which it is outside; a line's when one of its
    /// two points is).
    pub exits: Vec<(Feature, f64)>,
}

/// A point or a line of the request, by its index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    Point(usize),
    Line(usize),
}

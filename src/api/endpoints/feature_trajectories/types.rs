//! The wire types of /feature-trajectories.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::api::encode::{CborItems, WriteCbor};
use crate::api::wire::*;

/// Where G0 came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum G0Source {
    Given,
    Estimated,
}

/// Where the epipole came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EpipoleSource {
    Given,
    Estimated,
    /// K̂ b0/d* of the decomposition.
    Decomposition,
}

/// The reference plane Π: given with G0, the target's own, or virtual (through three
/// points of a non-coplanar target).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlaneKind {
    Given,
    Coplanar,
    Virtual,
}

/// Robust estimation.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Robust {
    /// Inlier threshold on the transfer error in the initial image (px). Without it the
    /// threshold comes from the noise the matches show (≥ 8 points; docs/MATH.md,
    /// "Outliers").
    #[serde(default, deserialize_with = "optional_number")]
    #[schema(nullable = false)]
    pub threshold_px: Option<f64>,
}

/// What robust estimation used.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct RobustWire {
    /// The inlier threshold of the model whose inliers were taken (px): the caller's, or
    /// the 99.9 % radius at σ̂ of its Sampson error (3.72 σ̂ for the homography, 3.29 σ̂
    /// for F).
    pub threshold_px: f64,
    /// σ̂ by least quantile of squares, when the threshold came from it (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub noise_px: Option<f64>,
    /// Matches that repeat an earlier one exactly, both positions (a detector's keypoint
    /// at one position with several orientations): merged into it for the estimation,
    /// each still with its own entry in `inliers`, `beta` and the samples, that of its
    /// original. Duplicates with different partners are kept, and judged as any match.
    pub duplicates_merged: usize,
    /// The model whose inliers were taken: `homography` (a plane), `plane_and_parallax` (a
    /// plane and the matches one F holds with it: a second face, or points off the
    /// plane), `fundamental` (F, the plane holding fewer than half). With either of the
    /// last two the target is not planned as coplanar.
    pub model: RobustModelWire,
}

/// The model robust estimation took the inliers of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RobustModelWire {
    Homography,
    PlaneAndParallax,
    Fundamental,
}

/// POST /feature-trajectories.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"points": [{"initial": [98.384115, 85.092257], "desired": [160.0, 120.0]}, {"initial": [227.023638, 144.151223], "desired": [320.0, 120.0]}, {"initial": [340.134584, 196.080951], "desired": [480.0, 120.0]}, {"initial": [12.312654, 270.056258], "desired": [160.0, 360.0]}, {"initial": [145.527932, 316.899173], "desired": [320.0, 360.0]}, {"initial": [262.769645, 358.125252], "desired": [480.0, 360.0]}], "k": [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]], "normal_hint": [0, 0, 1], "samples": 3, "image_size": [640, 480]}))]
pub struct FeatureTrajectoriesRequest {
    /// Matched points: at least 4, or with `lines` at least 4 features in all.
    #[serde(default)]
    pub points: Vec<PointPair>,
    /// Matched lines, each by two distinct points on it in each image (docs/MATH.md,
    /// "Lines"): the points need not correspond between the images.
    #[serde(default)]
    pub lines: Vec<LinePair>,
    /// G0; estimated from the points when absent.
    pub g0: Option<Matrix3>,
    /// Epipole in the initial image (homogeneous).
    pub epipole: Option<Vector3>,
    pub k: Option<Matrix3>,
    #[serde(default)]
    pub motion: MotionRequest,
    /// Number of evenly spaced samples on [0, 1], both ends included (default 11). Give
    /// at most one of `samples`, `times` and `times_s` (422 naming the second).
    #[schema(minimum = 2)]
    #[serde(default, deserialize_with = "optional_count")]
    pub samples: Option<u64>,
    /// Explicit sample times in [0, 1]. Not with `samples` or `times_s`.
    #[serde(default, deserialize_with = "optional_numbers")]
    pub times: Option<Vec<f64>>,
    /// Explicit sample times in seconds, in [0, `duration_s`] (needs `duration_s`). Not
    /// with `samples` or `times`.
    #[serde(default, deserialize_with = "optional_numbers")]
    pub times_s: Option<Vec<f64>>,
    #[serde(default, deserialize_with = "optional_number")]
    pub duration_s: Option<f64>,
    pub normal_hint: Option<Vector3>,
    #[serde(default, deserialize_with = "optional_number")]
    pub tolerance: Option<f64>,
    /// `[width, height]`: adds `visibility`.
    pub image_size: Option<ImageSize>,
    /// Three indices of points that define a virtual plane.
    pub plane_points: Option<Triple>,
    /// Estimate with MSAC and flag outliers.
    pub robust: Option<Robust>,
    /// Pixel tolerance under which one homography fits every point: overrides the test of
    /// plane or not (`plane_evidence`).
    #[serde(default, deserialize_with = "optional_number")]
    pub coplanar_tolerance_px: Option<f64>,
    /// The image noise of the matches, σ px in each coordinate (the tracker's or
    /// detector's): plane or not is then a χ² test at σ at every n ≥ 5, and `robust: {}`
    /// takes its thresholds from it at any n. Without it, the noise is estimated from ≥ 10
    /// matches, and 1 px is assumed for 5–9.
    #[serde(default, deserialize_with = "optional_number")]
    pub noise_px: Option<f64>,
    /// Keep every inlier point `margin_px` inside the image and in front of the camera for
    /// every t: the optimal path when it does, else a constrained one (needs `image_size`, `k`).
    pub keep_in_view: Option<KeepInView>,
    /// Choose `duration_s` as the shortest that keeps the points and the camera within
    /// these speeds (not with `duration_s`).
    pub limits: Option<SpeedLimitsWire>,
    /// Add the first-order covariance of every sᵢ*(t) and the 1σ of the camera pose, from
    /// the image noise (`noise_px`, or the noise ≥ 10 estimated points show; at most
    /// 20,000 point-samples, samples × points).
    #[serde(default)]
    pub uncertainty: bool,
}

/// A matched line: two distinct points on it in each image (the ends of a detected
/// segment, say), which need not correspond between the images.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LinePair {
    /// Two points of the line in the initial image.
    #[schema(min_items = 2, max_items = 2)]
    pub initial: [Point2; 2],
    /// Two points of the line in the desired image: the ones that travel.
    #[schema(min_items = 2, max_items = 2)]
    pub desired: [Point2; 2],
}

/// One sample of the feature trajectories (schema; serialized from flat storage).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FeatureSampleWire {
    pub t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub time_s: Option<f64>,
    /// sᵢ*(t) per point.
    pub points: Vec<Point2>,
    /// dsᵢ*/dt per point (per second when `duration_s` is given).
    pub velocities: Vec<Point2>,
    /// Zᵢ(t)/Z*ᵢ per point: the depth of each point relative to its depth in the desired
    /// view, known without a model (an image-based controller's interaction matrix needs it).
    pub depth_ratios: Vec<f64>,
    /// (ρ, θ) per line, x cos θ + y sin θ = ρ (px, rad; ViSP's convention): θ continuous
    /// in t, ρ ≥ 0 at t = 0. Absent without lines.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lines: Vec<Point2>,
    /// (ρ̇, θ̇) per line (per second when `duration_s` is given).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub line_velocities: Vec<Point2>,
    /// Zᵢ(t)/Z*ᵢ of the two desired points of each line.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub line_depth_ratios: Vec<Point2>,
}

/// A point or a line leaving the image (a line when one of its two points does).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ExitWire {
    /// The point's index, for a point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub point: Option<usize>,
    /// The line's index, for a line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub line: Option<usize>,
    /// First sample time at which it is outside.
    pub t: f64,
}

/// Whether the points stay in the image.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VisibilityWire {
    pub inside: bool,
    pub min_margin_px: f64,
    pub exits: Vec<ExitWire>,
}

/// The test of plane-or-not on the matches (docs/MATH.md, "Plane or not").
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PlaneEvidenceWire {
    /// Which test decided (docs/MATH.md, "Plane or not").
    pub test: PlaneTestWire,
    /// The image noise: σ̂ the matches show (`fisher`), or σ the test assumed (`noise_px`,
    /// or 1 px by default) (px).
    pub noise_px: f64,
    /// RMS Sampson error of the homography of all points (px).
    pub homography_rms_px: f64,
    /// RMS Sampson error of the fundamental matrix (px), when the test fitted one.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub fundamental_rms_px: Option<f64>,
    /// The test statistic (Fisher's T, or RSS_H / σ²) and its critical value at the 0.1 %
    /// level.
    pub statistic: f64,
    pub critical: f64,
    /// statistic ≤ critical: one homography explains the matches within their noise.
    pub coplanar: bool,
}

/// The test of plane or not: Fisher's F of the homography against the fundamental matrix
/// with the noise estimated from the matches (≥ 10; `fisher_calibrated` with `k`, against
/// the essential matrix; from 40 matches with `k`, `paired_calibrated`, the paired test
/// that lets each match's noise differ), or χ² of the homography's errors at the caller's `noise_px`
/// (`chi_square`) or at 1 px (`chi_square_default`, 5–9 matches).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlaneTestWire {
    Fisher,
    FisherCalibrated,
    PairedCalibrated,
    ChiSquare,
    ChiSquareDefault,
}

/// The first-order uncertainty of the plan (docs/MATH.md, "Uncertainty").
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct UncertaintyWire {
    /// The image noise propagated, σ̂ (px): `plane_evidence.noise_px`.
    pub noise_px: f64,
    /// Per sample, per point: the 2 × 2 covariance of sᵢ*(t) as [σxx, σxy, σyy] (px²).
    pub covariances: Vec<Vec<[f64; 3]>>,
    /// Per sample, per line: the 2 × 2 covariance of (ρ, θ) as [σρρ, σρθ, σθθ] (px²,
    /// px·rad, rad²). Absent without lines.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub line_covariances: Vec<Vec<[f64; 3]>>,
    /// Per sample, with a decomposition: the 1σ of the rotation vector (rad) and of b/d*.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub camera_sigma: Option<Vec<[f64; 2]>>,
}

/// Keep every point in view (needs `image_size` and `k`).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct KeepInView {
    /// Pixels every point keeps from the image border, for every t (≥ 0).
    #[serde(deserialize_with = "any_number")]
    pub margin_px: f64,
}

/// What the constrained planner did.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ConstraintWire {
    /// False: the optimal path keeps every point in view and is returned unchanged.
    pub active: bool,
    /// J = ∫ ‖r̈‖² + ‖b̈/d*‖² dt of the returned path.
    pub cost: f64,
    /// J of the optimal path.
    pub optimal_cost: f64,
    /// cost / optimal_cost (≥ 1).
    pub cost_ratio: f64,
    /// The smallest distance of a point to the border over every t in [0, 1], certified.
    pub min_margin_px: f64,
    /// The smallest depth ratio Zᵢ/Z*ᵢ over every t.
    pub min_depth_ratio: f64,
    /// Iterations of the planner (0 when inactive).
    pub iterations: usize,
}

/// Response of POST /feature-trajectories.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeatureTrajectoriesResponse {
    pub motion: Motion,
    /// The collineation used, in the scale where G(1) = I.
    pub g0: Matrix3,
    pub g0_source: G0Source,
    pub plane: PlaneKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub plane_points: Option<Triple>,
    /// How plane-or-not was decided (estimated points, no `coplanar_tolerance_px`): from
    /// the noise ≥ 10 matches show, or at `noise_px` (1 px by default for 5–9).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub plane_evidence: Option<PlaneEvidenceWire>,
    /// What robust estimation used, when `robust` was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub robust: Option<RobustWire>,
    /// λ with G0 = λ G(0), G0 the given or estimated collineation (an estimate has an arbitrary scale).
    pub scale: f64,
    /// e0 (null for pure rotation).
    #[schema(required = true)]
    pub epipole: Option<Vector3>,
    /// Null without an epipole.
    #[schema(required = true)]
    pub epipole_source: Option<EpipoleSource>,
    pub beta: Vec<f64>,
    pub residual_px: Vec<f64>,
    pub inliers: Vec<bool>,
    /// β of the two desired points of each line (0 on the reference plane).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub line_beta: Vec<[f64; 2]>,
    /// Per line, the largest distance of its points to the transferred line at t = 0
    /// (px); 0 for a line off the plane, whose β makes it exact.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub line_residual_px: Vec<f64>,
    /// Per line, whether it is an inlier (only a plane's lines can be judged).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub line_inliers: Vec<bool>,
    #[schema(value_type = Vec<FeatureSampleWire>)]
    pub samples: FeatureSamples,
    /// The camera pose at every sample, when there is a decomposition (K given).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub camera: Option<Vec<CameraWire>>,
    /// With `keep_in_view`: whether the path had to leave the optimal one, and its cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub constraint: Option<ConstraintWire>,
    /// With `limits`: the duration chosen and the limit that binds.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub limits: Option<TimedWire>,
    /// With `uncertainty: true`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub uncertainty: Option<UncertaintyWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub visibility: Option<VisibilityWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub decomposition: Option<DecompositionWire>,
    pub warnings: Vec<String>,
}

/// The sampled trajectories in flat storage, serialized as `[FeatureSampleWire, …]`
/// without building a tree of per-sample vectors.
#[derive(Debug, Clone, Default)]
pub struct FeatureSamples {
    pub times: Vec<f64>,
    pub duration_s: Option<f64>,
    pub point_count: usize,
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub depth_ratios: Vec<f64>,
    pub line_count: usize,
    pub lines: Vec<[f64; 2]>,
    pub line_velocities: Vec<[f64; 2]>,
    pub line_depth_ratios: Vec<[f64; 2]>,
}

/// One sample of [`FeatureSamples`] as it is written: a [`FeatureSampleWire`] that
/// borrows its points.
#[derive(Serialize)]
pub struct SampleView<'a> {
    pub t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    pub points: &'a [[f64; 2]],
    pub velocities: &'a [[f64; 2]],
    pub depth_ratios: &'a [f64],
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    pub lines: &'a [[f64; 2]],
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    pub line_velocities: &'a [[f64; 2]],
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    pub line_depth_ratios: &'a [[f64; 2]],
}

impl Serialize for FeatureSamples {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = serializer.serialize_seq(Some(self.times.len()))?;
        for k in 0..self.times.len() {
            seq.serialize_element(&self.view(k))?;
        }
        seq.end()
    }
}

impl FeatureSamples {
    /// Sample `k` as it is written.
    pub fn view(&self, k: usize) -> SampleView<'_> {
        let (n, m, t) = (self.point_count, self.line_count, self.times[k]);
        SampleView {
            t,
            time_s: self.duration_s.map(|d| t * d),
            points: &self.points[k * n..(k + 1) * n],
            velocities: &self.velocities[k * n..(k + 1) * n],
            depth_ratios: &self.depth_ratios[k * n..(k + 1) * n],
            lines: &self.lines[k * m..(k + 1) * m],
            line_velocities: &self.line_velocities[k * m..(k + 1) * m],
            line_depth_ratios: &self.line_depth_ratios[k * m..(k + 1) * m],
        }
    }
}

impl WriteCbor for SampleView<'_> {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        let lines = [
            ("lines", self.lines),
            ("line_velocities", self.line_velocities),
            ("line_depth_ratios", self.line_depth_ratios),
        ];
        let with_lines = !self.lines.is_empty();
        w.times(if with_lines { 7 } else { 4 }, self.t, self.time_s);
        let pairs = |w: &mut CborItems<'_>, key: &str, points: &[[f64; 2]]| {
            w.key(key);
            w.array(points.len() as u64);
            for p in points {
                w.floats(p);
            }
        };
        pairs(w, "points", self.points);
        pairs(w, "velocities", self.velocities);
        w.key("depth_ratios");
        w.array(self.depth_ratios.len() as u64);
        for &d in self.depth_ratios {
            w.f64(d);
        }
        if with_lines {
            for (key, values) in lines {
                pairs(w, key, values);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::encode::write_cbor;

    fn same_bytes<T: WriteCbor + Serialize>(value: &T) {
        let (mut by_hand, mut by_serde) = (Vec::new(), Vec::new());
        let mut w = CborItems::new(&mut by_hand);
        value.write_cbor(&mut w);
        let hand = w.written();
        assert_eq!(hand, write_cbor(&mut by_serde, value));
        assert_eq!(by_hand, by_serde);
    }

    #[test]
    fn the_items_are_written_as_minicbor_serde_writes_them() {
        for time_s in [None, Some(2.5)] {
            for n in [0, 1, 30] {
                let points: Vec<[f64; 2]> = (0..n).map(|i| [i as f64 / 3.0, -0.0]).collect();
                let depths: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 / 7.0).collect();
                same_bytes(&SampleView {
                    t: 0.5,
                    time_s,
                    points: &points,
                    velocities: &points,
                    depth_ratios: &depths,
                    lines: &points,
                    line_velocities: &points,
                    line_depth_ratios: &points,
                });
                same_bytes(&SampleView {
                    t: 0.5,
                    time_s,
                    points: &points,
                    velocities: &points,
                    depth_ratios: &depths,
                    lines: &[],
                    line_velocities: &[],
                    line_depth_ratios: &[],
                });
            }
        }
    }
}

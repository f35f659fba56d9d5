//! The uncertainty of s*(t) (docs/MATH.md, "Uncertainty"): first-order propagation of
//! the image noise through the whole estimate — G0, the plane, the epipole, βᵢ — to the
//! trajectories and the camera pose.
//!
//! With independent noise of σ px on each of the 4n image coordinates, the covariance of
//! any output y is σ² J Jᵀ with J = ∂y/∂(x*, x0). J is taken column by column by central
//! differences of the pipeline itself, with its discrete decisions (motion class, plane,
//! decomposition chosen by the hints) held as planned, so that it is the derivative of
//! the estimate actually returned.

use crate::geometry::deadline::Deadline;
use crate::geometry::error::Result;
use crate::geometry::estimation::Point;
use crate::geometry::features::{self, FeatureInput, FeaturePlan, Plane, SampleBuffers};
use crate::geometry::path::collineation::MotionRequest;
use crate::geometry::{Motion, Times};

/// The step of the central differences, in pixels: far below any tracker's noise, far
/// above the rounding of the pipeline.
const STEP_PX: f64 = 1e-4;

/// Every sample's points, and poses (rotation vector, b/d*), of one replanned input.
type Sampled = (Vec<[f64; 2]>, Vec<[f64; 6]>);

/// The propagated covariances.
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// σ used, px.
    pub noise_px: f64,
    /// Per sample and point, row-major like the samples: [σxx, σxy, σyy] (px²).
    pub covariances: Vec<[f64; 3]>,
    /// Per sample, with a decomposition: the 1σ of the rotation vector and of b/d*, each
    /// the root of the trace of its 3 × 3 covariance.
    pub pose_sigma: Option<Vec<[f64; 2]>>,
}

/// The input that replans `plan` with its decisions held: the resolved motion class, the
/// plane (coplanar, or the same three points), and the same hints.
fn held<'a>(input: &FeatureInput<'a>, plan: &'a FeaturePlan) -> FeatureInput<'a> {
    let mut held = input.clone();
    held.held_inliers = Some((plan.estimated(), plan.robust));
    held.motion = match plan.path.motion() {
        Motion::None => input.motion,
        Motion::General => MotionRequest::General,
        Motion::Rotation => MotionRequest::Rotation,
        Motion::Translation => MotionRequest::Translation,
    };
    match plan.plane {
        Plane::Coplanar => held.coplanar_tolerance_px = Some(f64::MAX),
        Plane::Virtual(p) => held.plane_points = Some(p),
        Plane::Given => {}
    }
    held
}

/// Propagate noise of `noise_px` through `plan` (planned from `input`) to every sample of
/// `times` (velocities are not propagated). Costs 8n replans and samplings; gives up at
/// `deadline`.
pub fn propagate(
    input: &FeatureInput<'_>,
    plan: &FeaturePlan,
    times: &Times,
    noise_px: f64,
    deadline: Deadline,
) -> Result<Uncertainty> {
    let n = input.initial.len();
    let samples = times.len();
    let with_pose = plan.camera_pose(0.0).is_some();
    let mut covariances = vec![[0.0; 3]; samples * n];
    let mut pose_var = vec![[0.0; 2]; if with_pose { samples } else { 0 }];
    let held = FeatureInput {
        deadline,
        ..held(input, plan)
    };
    let (mut initial, mut desired) = (input.initial.to_vec(), input.desired.to_vec());
    let mut buffers = SampleBuffers::with_capacity(n);
    // One side of a difference: every sample's points and poses of the replanned input.
    let mut side = |initial: &[Point], desired: &[Point]| -> Result<Sampled> {
        let replanned = features::plan(&FeatureInput {
            initial,
            desired,
            ..held.clone()
        })?;
        let mut points = Vec::with_capacity(samples * n);
        let mut poses = Vec::with_capacity(if with_pose { samples } else { 0 });
        for t in times.iter() {
            buffers.clear();
            replanned.sample_at(t, 1.0, &mut buffers)?;
            points.extend_from_slice(&buffers.points);
            if with_pose {
                if let Some(p) = replanned.camera_pose(t) {
                    poses.push([
                        p.rotation.x,
                        p.rotation.y,
                        p.rotation.z,
                        p.translation.x,
                        p.translation.y,
                        p.translation.z,
                    ]);
                }
            }
        }
        Ok((points, poses))
    };
    let variance = noise_px * noise_px;
    for coordinate in 0..4 * n {
        deadline.check()?;
        let (i, image, axis) = (coordinate / 4, (coordinate / 2) % 2, coordinate % 2);
        let moved = |set: &mut Vec<Point>, by: f64| set[i][axis] += by;
        let target = if image == 0 {
            &mut desired
        } else {
            &mut initial
        };
        moved(target, STEP_PX);
        let plus = side(&initial, &desired);
        let target = if image == 0 {
            &mut desired
        } else {
            &mut initial
        };
        moved(target, -2.0 * STEP_PX);
        let minus = side(&initial, &desired);
        let target = if image == 0 {
            &mut desired
        } else {
            &mut initial
        };
        moved(target, STEP_PX);
        let ((p_plus, q_plus), (p_minus, q_minus)) = (plus?, minus?);
        for (k, c) in covariances.iter_mut().enumerate() {
            let dx = (p_plus[k][0] - p_minus[k][0]) / (2.0 * STEP_PX);
            let dy = (p_plus[k][1] - p_minus[k][1]) / (2.0 * STEP_PX);
            c[0] += variance * dx * dx;
            c[1] += variance * dx * dy;
            c[2] += variance * dy * dy;
        }
        for (k, v) in pose_var.iter_mut().enumerate() {
            if let (Some(a), Some(b)) = (q_plus.get(k), q_minus.get(k)) {
                for c in 0..6 {
                    let d = (a[c] - b[c]) / (2.0 * STEP_PX);
                    v[c / 3] += variance * d * d;
                }
            }
        }
    }
    Ok(Uncertainty {
        noise_px,
        covariances,
        pose_sigma: with_pose.then(|| {
            pose_var
                .iter()
                .map(|v| [v[0].sqrt(), v[1].sqrt()])
                .collect()
        }),
    })
}

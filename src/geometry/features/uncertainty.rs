//! The uncertainty of s*(t) (docs/MATH.md, "Uncertainty"): first-order propagation of
//! the image noise through the whole estimate — G0, the plane, the epipole, βᵢ — to the
//! trajectories and the camera pose.
//!
//! With independent noise of σ px on each of the 4n image coordinates, the covariance of
//! any output y is σ² J Jᵀ with J = ∂y/∂(x*, x0). J is taken column by column by central
//! differences of the pipeline itself, with its discrete decisions (motion class, plane,
//! decomposition chosen by the hints) held as planned, so that it is the derivative of
//! the estimate actually returned.

use super::input::{FeatureInput, Plane};
use super::pipeline;
use super::plan::FeaturePlan;
use super::sampling::SampleBuffers;
use crate::geometry::deadline::Deadline;
use crate::geometry::error::Result;
use crate::geometry::estimation::lines::LineMatch;
use crate::geometry::estimation::Point;
use crate::geometry::path::collineation::Motion;
use crate::geometry::path::collineation::MotionRequest;
use crate::geometry::times::Times;

/// The step of the central differences, in pixels: far below any tracker's noise, far
/// above the rounding of the pipeline.
const STEP_PX: f64 = 1e-4;

/// Every sample's points, lines' (ρ, θ), and poses (rotation vector, b/d*), of one
/// replanned input.
type Sampled = (Vec<[f64; 2]>, Vec<[f64; 2]>, Vec<[f64; 6]>);

/// The propagated covariances.
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// σ used, px.
    pub noise_px: f64,
    /// Per sample and point, row-major like the samples: [σxx, σxy, σyy] (px²).
    pub covariances: Vec<[f64; 3]>,
    /// Per sample and line: the covariance of (ρ, θ) as [σρρ, σρθ, σθθ] (px², px·rad,
    /// rad²).
    pub line_covariances: Vec<[f64; 3]>,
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

/// The image coordinates noise moves: 4 per point (x*, y*, x0, y0), then 8 per line
/// (its two desired points, then its two initial ones).
#[derive(Clone)]
struct Coordinates {
    initial: Vec<Point>,
    desired: Vec<Point>,
    lines: Vec<([Point; 2], [Point; 2])>,
}

impl Coordinates {
    fn count(&self) -> usize {
        4 * self.initial.len() + 8 * self.lines.len()
    }

    fn nudge(&mut self, c: usize, by: f64) {
        let n = self.initial.len();
        if c < 4 * n {
            let (i, image, axis) = (c / 4, (c / 2) % 2, c % 2);
            let set = if image == 0 {
                &mut self.desired
            } else {
                &mut self.initial
            };
            set[i][axis] += by;
        } else {
            let c = c - 4 * n;
            let (j, k) = (c / 8, c % 8);
            let (initial, desired) = &mut self.lines[j];
            let set = if k < 4 { desired } else { initial };
            set[(k % 4) / 2][k % 2] += by;
        }
    }
}

/// Propagate noise of `noise_px` through `plan` (planned from `input`) to every sample of
/// `times` (velocities are not propagated). Costs 8n + 16m replans and samplings (n
/// points, m lines); gives up at `deadline`.
pub fn propagate(
    input: &FeatureInput<'_>,
    plan: &FeaturePlan,
    times: &Times,
    noise_px: f64,
    deadline: Deadline,
) -> Result<Uncertainty> {
    let (n, m) = (input.initial.len(), input.lines.len());
    let samples = times.len();
    let with_pose = plan.camera_pose(0.0).is_some();
    let mut covariances = vec![[0.0; 3]; samples * n];
    let mut line_covariances = vec![[0.0; 3]; samples * m];
    let mut pose_var = vec![[0.0; 2]; if with_pose { samples } else { 0 }];
    let held = FeatureInput {
        deadline,
        ..held(input, plan)
    };
    let mut coordinates = Coordinates {
        initial: input.initial.to_vec(),
        desired: input.desired.to_vec(),
        lines: input
            .lines
            .iter()
            .map(|l| (*l.initial(), *l.desired()))
            .collect(),
    };
    let mut buffers = SampleBuffers::with_capacity(plan.tracked_count());
    // One side of a difference: every sample's points, lines and poses of the replanned
    // input.
    let mut side = |c: &Coordinates| -> Result<Sampled> {
        let lines = LineMatch::all(&c.lines)?;
        let replanned = pipeline::plan(&FeatureInput {
            initial: &c.initial,
            desired: &c.desired,
            lines: &lines,
            ..held.clone()
        })?;
        let mut points = Vec::with_capacity(samples * n);
        let mut polar = Vec::with_capacity(samples * m);
        let mut poses = Vec::with_capacity(if with_pose { samples } else { 0 });
        for t in times.iter() {
            replanned.sample_at(t, 1.0, &mut buffers)?;
            points.extend_from_slice(buffers.points());
            polar.extend_from_slice(&buffers.lines);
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
        Ok((points, polar, poses))
    };
    let variance = noise_px * noise_px;
    let accumulate = |into: &mut [[f64; 3]], plus: &[[f64; 2]], minus: &[[f64; 2]]| {
        for (k, c) in into.iter_mut().enumerate() {
            let dx = (plus[k][0] - minus[k][0]) / (2.0 * STEP_PX);
            let dy = (plus[k][1] - minus[k][1]) / (2.0 * STEP_PX);
            c[0] += variance * dx * dx;
            c[1] += variance * dx * dy;
            c[2] += variance * dy * dy;
        }
    };
    for coordinate in 0..coordinates.count() {
        deadline.check()?;
        coordinates.nudge(coordinate, STEP_PX);
        let plus = side(&coordinates);
        coordinates.nudge(coordinate, -2.0 * STEP_PX);
        let minus = side(&coordinates);
        coordinates.nudge(coordinate, STEP_PX);
        let ((p_plus, l_plus, q_plus), (p_minus, l_minus, q_minus)) = (plus?, minus?);
        accumulate(&mut covariances, &p_plus, &p_minus);
        accumulate(&mut line_covariances, &l_plus, &l_minus);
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
        line_covariances,
        pose_sigma: with_pose.then(|| {
            pose_var
                .iter()
                .map(|v| [v[0].sqrt(), v[1].sqrt()])
                .collect()
        }),
    })
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::geometry::deadline::Deadline;
    use crate::geometry::error::GeometryError;
    use crate::geometry::estimation::noise_scale::NOISE_FITS;
    use crate::geometry::estimation::InlierThreshold;
    use crate::geometry::estimation::Point;
    use crate::geometry::features::pipeline::plan;

    use crate::geometry::intrinsics::Intrinsics;
    use crate::geometry::linalg::{Mat3, Vec3};
    use crate::geometry::times::Times;

    /// 40 matches of a non-planar scene, 4 of them wrong.
    fn matches() -> (Vec<Point>, Vec<Point>) {
        matches_of(40)
    }

    /// `n` matches of a non-planar scene, one in ten wrong.
    fn matches_of(n: usize) -> (Vec<Point>, Vec<Point>) {
        let mut state = 7u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let r = crate::geometry::path::rotation::exp_so3(&Vec3::new(0.05, -0.1, 0.08));
        let t = Vec3::new(0.1, 0.05, 0.02);
        let k = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        let (mut desired, mut initial) = (Vec::new(), Vec::new());
        for j in 0..n {
            let x = Vec3::new(unit() - 0.5, unit() - 0.5, 2.0 + unit());
            let (a, b) = (k * x, k * (r * x + t));
            desired.push(Point::new(a.x / a.z, a.y / a.z));
            let wrong = if j % 10 == 3 { 40.0 } else { 0.0 };
            initial.push(Point::new(
                b.x / b.z + wrong + 0.3 * (unit() - 0.5),
                b.y / b.z,
            ));
        }
        (desired, initial)
    }

    fn intrinsics() -> Intrinsics {
        let k = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        Intrinsics::new(k, "k").unwrap()
    }

    /// The matches with K, `robust: {}`, and everything else by default.
    fn robust_input<'a>(
        initial: &'a [Point],
        desired: &'a [Point],
        k: &'a Intrinsics,
        deadline: Deadline,
    ) -> FeatureInput<'a> {
        FeatureInput {
            k: Some(k),
            robust: Some(InlierThreshold::FromNoise),
            deadline,
            ..FeatureInput::of_matches(initial, desired)
        }
    }

    #[test]
    fn robust_uncertainty_fits_the_noise_model_once_not_per_replan() {
        let (desired, initial) = matches();
        let k = intrinsics();
        let input = robust_input(&initial, &desired, &k, Deadline::NONE);
        NOISE_FITS.with(|c| c.set(0));
        let plan = plan(&input).unwrap();
        assert_eq!(NOISE_FITS.with(Cell::get), 1);
        let evidence = plan.plane_evidence.expect("the data decided the plane");
        let times = Times::evenly(3).unwrap();
        let u = propagate(&input, &plan, &times, evidence.noise_px, Deadline::NONE).unwrap();
        assert_eq!(u.covariances.len(), 3 * 40);
        assert_eq!(
            NOISE_FITS.with(Cell::get),
            1,
            "the 320 replans hold the first plan's inliers"
        );
    }

    #[test]
    fn robust_estimation_and_uncertainty_stop_at_their_deadline() {
        use std::time::{Duration, Instant};
        let k = intrinsics();
        let (desired, initial) = matches_of(20_000);
        let started = Instant::now();
        let deadline = Deadline::at(started + Duration::from_millis(50));
        let input = robust_input(&initial, &desired, &k, deadline);
        assert_eq!(plan(&input).unwrap_err(), GeometryError::DeadlinePassed);
        let late = started.elapsed();
        eprintln!("robust, 20,000 matches: gave up {late:?} after starting, 50 ms allowed");
        assert!(late < Duration::from_millis(150), "robust: {late:?}");
        // 2,000 points: 16,000 replans for uncertainty, each a few milliseconds.
        let (desired, initial) = (&desired[..2000], &initial[..2000]);
        let planned = plan(&FeatureInput {
            initial,
            desired,
            robust: None,
            deadline: Deadline::NONE,
            ..input.clone()
        })
        .unwrap();
        let times = Times::evenly(5).unwrap();
        let started = Instant::now();
        let deadline = Deadline::at(started + Duration::from_millis(50));
        let held = FeatureInput {
            initial,
            desired,
            robust: None,
            ..input.clone()
        };
        let e = propagate(&held, &planned, &times, 0.5, deadline).unwrap_err();
        assert_eq!(e, GeometryError::DeadlinePassed);
        let late = started.elapsed();
        eprintln!("uncertainty, 2,000 points: gave up {late:?} after starting, 50 ms allowed");
        assert!(late < Duration::from_millis(150), "uncertainty: {late:?}");
    }
}

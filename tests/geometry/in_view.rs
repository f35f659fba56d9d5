//! Keeping the target in view, against projected ground truth: scenes whose optimal path
//! leaves the image, planned with `keep_in_view`, the returned camera path projected from
//! the scene's 3-D points.

use crate::support::scene::{leaving_view, matches, plane_through, Class, Rng, Scene, V3};
use nalgebra::{Rotation3, Vector2};
use servopath::geometry::features::{self, FeatureInput, FeaturePlan, Plane};
use servopath::geometry::{Deadline, GeometryError, Intrinsics, MotionRequest, Times};

const MARGIN: f64 = 10.0;

fn plan_of(scene: &Scene, xs: &[V3], k: &Intrinsics) -> Result<FeaturePlan, GeometryError> {
    let (initial, desired) = matches(scene, xs);
    features::plan(&FeatureInput {
        k: Some(k),
        motion: MotionRequest::General,
        normal_hint: Some(scene.normal),
        ..FeatureInput::of_matches(&initial, &desired)
    })
}

/// The projection of X* from the pose (rotation vector, b/d*) of the returned path.
fn project(scene: &Scene, d_star: f64, x: &V3, rotation: &V3, translation: &V3) -> ([f64; 2], f64) {
    let r = Rotation3::new(*rotation).into_inner();
    let cam = r * x + translation * d_star;
    let p = scene.k * cam;
    ([p.x / p.z, p.y / p.z], cam.z / x.z)
}

#[test]
fn constrained_paths_keep_every_point_in_view_and_are_imaged_exactly() {
    let mut rng = Rng::new(22);
    let mut ratios = Vec::new();
    for case in 0..30 {
        let points = 4 + case % 17;
        let coplanar = case % 2 == 0 || points < 8;
        let (scene, xs) = leaving_view(&mut rng, MARGIN, points, coplanar);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut plan = plan_of(&scene, &xs, &k).unwrap();
        let size = [scene.width, scene.height];
        let found = plan
            .keep_in_view(&k, size, MARGIN, Deadline::NONE)
            .unwrap_or_else(|e| panic!("case {case} ({points} points): {e}"));
        assert!(
            found.active,
            "case {case}: the optimal path leaves the image"
        );
        // b/d* is in units of the distance to the plan's plane: a virtual one through three
        // of the points when they are not coplanar.
        let d_star = match plan.plane {
            Plane::Virtual([a, b, c]) => plane_through(&xs[a], &xs[b], &xs[c]).1,
            _ => scene.distance,
        };
        let ratio = found.cost / found.optimal_cost;
        assert!(ratio >= 1.0, "case {case}: {ratio}");
        ratios.push(ratio);
        // The samples are the projections of the path (the model-free imaging is exact),
        // and the depth ratios are Zᵢ/Z*ᵢ.
        let tr = plan
            .trajectories(&Times::evenly(51).unwrap(), None, Some(size))
            .unwrap();
        for (k_t, t) in tr.times.iter().enumerate() {
            let pose = plan.camera_pose(*t).unwrap();
            for (j, x) in xs.iter().enumerate() {
                let (p, depth) = project(&scene, d_star, x, &pose.rotation, &pose.translation);
                let s = tr.sample_points(k_t)[j];
                assert!(
                    (s[0] - p[0]).abs() < 1e-6 && (s[1] - p[1]).abs() < 1e-6,
                    "case {case} t {t}: {s:?} {p:?}"
                );
                let d = tr.sample_depth_ratios(k_t)[j];
                assert!((d - depth).abs() < 1e-9 * depth, "case {case}: {d} {depth}");
            }
        }
        // 10,000 poses of the returned path, projected from the 3-D points.
        for i in 0..=10_000 {
            let t = i as f64 / 10_000.0;
            let pose = plan.camera_pose(t).unwrap();
            for (j, x) in xs.iter().enumerate() {
                let (p, depth) = project(&scene, d_star, x, &pose.rotation, &pose.translation);
                let m = p[0].min(size[0] - p[0]).min(p[1]).min(size[1] - p[1]);
                assert!(
                    m >= MARGIN - 1e-9 && depth > 0.0,
                    "case {case} point {j} t {t}: margin {m}, depth {depth}"
                );
            }
        }
        assert!(tr.visibility.as_ref().unwrap().inside);
        // The ends are the two images.
        let (initial, desired) = matches(&scene, &xs);
        for (j, (a, b)) in initial.iter().zip(&desired).enumerate() {
            let (s0, s1) = (tr.sample_points(0)[j], tr.sample_points(50)[j]);
            assert!(
                (Vector2::new(s0[0], s0[1]) - a).norm() < 1e-6,
                "case {case}"
            );
            assert!(
                (Vector2::new(s1[0], s1[1]) - b).norm() < 1e-9,
                "case {case}"
            );
        }
    }
    ratios.sort_by(f64::total_cmp);
    eprintln!(
        "cost ratios of 30 constrained paths: median {:.4}, worst {:.4}",
        ratios[15], ratios[29]
    );
}

#[test]
fn a_path_in_view_is_returned_unchanged_and_a_desired_image_on_the_border_is_refused() {
    let mut rng = Rng::new(7);
    let mut checked = 0;
    while checked < 10 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 4 + 2 * checked, 0);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let size = [scene.width, scene.height];
        let mut plan = plan_of(&scene, &xs, &k).unwrap();
        let times = Times::evenly(21).unwrap();
        let before = plan.trajectories(&times, None, Some(size)).unwrap();
        let margin = before.visibility.as_ref().unwrap().min_margin_px;
        // Only scenes whose every sample is well inside.
        if margin <= 4.0 {
            continue;
        }
        checked += 1;
        // A quarter of the margin the samples keep: the path keeps it between them too,
        // and comes back bit for bit.
        let found = plan
            .keep_in_view(&k, size, 0.25 * margin, Deadline::NONE)
            .unwrap();
        assert!(!found.active, "{found:?}");
        assert_eq!(found.cost, found.optimal_cost);
        assert_eq!(plan.trajectories(&times, None, Some(size)).unwrap(), before);
        // A margin of nearly half the image: the desired image already violates it.
        let wide = 0.49 * size[0].min(size[1]);
        let err = plan
            .keep_in_view(&k, size, wide, Deadline::NONE)
            .unwrap_err();
        assert!(
            matches!(&err, GeometryError::Invalid { field, .. } if field == "keep_in_view"),
            "{err}"
        );
    }
}

#[test]
fn an_exit_between_two_samples_is_caught() {
    let mut rng = Rng::new(99);
    let (scene, xs) = leaving_view(&mut rng, MARGIN, 6, true);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let size = [scene.width, scene.height];
    let mut plan = plan_of(&scene, &xs, &k).unwrap();
    // Two samples, t = 0 and 1: both inside.
    let two = plan
        .trajectories(&Times::evenly(2).unwrap(), None, Some(size))
        .unwrap();
    assert!(two.visibility.unwrap().inside);
    let found = plan.keep_in_view(&k, size, MARGIN, Deadline::NONE).unwrap();
    assert!(found.active);
}

/// The largest image speed of any point and the camera's speeds over 10,001 samples of
/// the plan's path with `duration`, per second.
fn dense_peaks(plan: &FeaturePlan, duration: f64) -> (f64, f64, f64) {
    let times = Times::evenly(10_001).unwrap();
    let tr = plan.trajectories(&times, Some(duration), None).unwrap();
    let pixel = tr
        .velocities
        .iter()
        .map(|v| v[0].hypot(v[1]))
        .fold(0.0, f64::max);
    // The camera's speeds by central differences of its poses (h = 1e-4: the angle of a
    // smaller rotation loses digits in nalgebra's logarithm).
    let (mut rotation, mut translation) = (0.0f64, 0.0f64);
    let h = 1e-4;
    for t in tr.times.iter().map(|t| t.clamp(h, 1.0 - h)) {
        let (a, b) = (
            plan.camera_pose(t - h).unwrap(),
            plan.camera_pose(t + h).unwrap(),
        );
        let (ra, rb) = (
            Rotation3::new(a.rotation).into_inner(),
            Rotation3::new(b.rotation).into_inner(),
        );
        let w = Rotation3::from_matrix_unchecked(rb * ra.transpose()).scaled_axis();
        rotation = rotation.max(w.norm() / (2.0 * h) / duration);
        translation =
            translation.max((b.translation - a.translation).norm() / (2.0 * h) / duration);
    }
    (pixel, rotation, translation)
}

#[test]
fn speed_limits_choose_the_shortest_duration_on_optimal_and_constrained_paths() {
    use servopath::geometry::features::SampleBuffers;
    use servopath::geometry::path::speed::{shortest_duration, Binding, SpeedLimits};
    let mut rng = Rng::new(5);
    for case in 0..6 {
        let (scene, xs) = leaving_view(&mut rng, MARGIN, 6 + case, true);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut plan = plan_of(&scene, &xs, &k).unwrap();
        if case % 2 == 1 {
            let found = plan
                .keep_in_view(&k, [scene.width, scene.height], MARGIN, Deadline::NONE)
                .unwrap();
            assert!(found.active);
        }
        for (limits, binding) in [
            (
                SpeedLimits {
                    pixel: Some(300.0),
                    ..Default::default()
                },
                Binding::Pixel,
            ),
            (
                SpeedLimits {
                    rotation: Some(0.2),
                    ..Default::default()
                },
                Binding::Rotation,
            ),
            (
                SpeedLimits {
                    translation: Some(0.1),
                    ..Default::default()
                },
                Binding::Translation,
            ),
            (
                SpeedLimits {
                    pixel: Some(1e6),
                    rotation: Some(1e3),
                    translation: Some(1e-3),
                },
                Binding::Translation,
            ),
        ] {
            let mut buffers = SampleBuffers::default();
            let timed =
                shortest_duration(&limits, Deadline::NONE, |t| plan.speeds(t, &mut buffers))
                    .unwrap();
            assert_eq!(timed.binding, binding, "case {case}");
            let (pixel, rotation, translation) = dense_peaks(&plan, timed.duration_s);
            let peaks = [
                (limits.pixel, pixel, Binding::Pixel),
                (limits.rotation, rotation, Binding::Rotation),
                (limits.translation, translation, Binding::Translation),
            ];
            for (limit, peak, which) in peaks {
                let Some(limit) = limit else { continue };
                // The camera's speeds are differences of poses here: 1e-6 relative.
                assert!(
                    peak <= limit * (1.0 + 1e-6),
                    "case {case} {which:?}: {peak} > {limit}"
                );
                if which == binding {
                    assert!(
                        peak >= limit * (1.0 - 1e-3),
                        "case {case} {which:?}: {peak} < {limit}"
                    );
                }
            }
        }
    }
}

#[test]
fn depth_ratios_are_those_of_the_scene_on_the_optimal_path() {
    let mut rng = Rng::new(41);
    for case in 0..20 {
        let mut scene = Scene::visible(&mut rng, Class::General);
        let off = if case % 2 == 0 { 0 } else { 6 };
        let xs = scene.points(&mut rng, 8, off);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let plan = plan_of(&scene, &xs, &k).unwrap();
        let tr = plan
            .trajectories(&Times::evenly(21).unwrap(), None, None)
            .unwrap();
        scene.width = scene.width.max(1.0);
        for (s, &t) in tr.times.iter().enumerate() {
            for (j, x) in xs.iter().enumerate() {
                let truth = (scene.rotation_at(t) * x + scene.translation_at(t)).z / x.z;
                let got = tr.sample_depth_ratios(s)[j];
                assert!(
                    (got - truth).abs() <= 1e-9 * truth,
                    "case {case} t {t} point {j}: {got} {truth}"
                );
            }
        }
    }
}

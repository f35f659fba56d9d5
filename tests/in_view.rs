//! Keeping the target in view, against projected ground truth: scenes whose optimal path
//! leaves the image, planned with `keep_in_view`, the returned camera path projected from
//! the scene's 3-D points.

mod support;

use nalgebra::{Rotation3, Vector2};
use servopath::geometry::features::{
    self, FeatureInput, FeaturePlan, Plane, DEFAULT_COPLANAR_TOLERANCE_PX,
};
use servopath::geometry::{Deadline, GeometryError, Intrinsics, MotionRequest, Times};
use support::scene::{matches, plane_through, Class, Rng, Scene, V3};

const MARGIN: f64 = 10.0;

fn plan_of(scene: &Scene, xs: &[V3], k: &Intrinsics) -> Result<FeaturePlan, GeometryError> {
    let (initial, desired) = matches(scene, xs);
    features::plan(&FeatureInput {
        initial: &initial,
        desired: &desired,
        g0: None,
        epipole: None,
        k: Some(k),
        motion: MotionRequest::General,
        normal_hint: Some(scene.normal),
        tolerance: 1e-6,
        plane_points: None,
        robust_threshold_px: None,
        coplanar_tolerance_px: DEFAULT_COPLANAR_TOLERANCE_PX,
    })
}

/// The projection of X* from the pose (rotation vector, b/d*) of the returned path.
fn project(scene: &Scene, d_star: f64, x: &V3, rotation: &V3, translation: &V3) -> ([f64; 2], f64) {
    let r = Rotation3::new(*rotation).into_inner();
    let cam = r * x + translation * d_star;
    let p = scene.k * cam;
    ([p.x / p.z, p.y / p.z], cam.z / x.z)
}

/// A scene whose optimal path leaves the image by the margin between two images that
/// respect it: the initial camera on an orbit about the target (a rotation of 0.9–1.3 rad
/// about an axis in the image plane, with the translation that keeps the target ahead),
/// the target spread over the desired image, its plane facing both cameras.
fn leaving_scene(rng: &mut Rng, points: usize, coplanar: bool) -> (Scene, Vec<V3>) {
    loop {
        let mut scene = Scene::visible(rng, Class::General);
        let a = rng.range(0.0, std::f64::consts::TAU);
        let axis = V3::new(a.cos(), a.sin(), 0.0);
        let angle = rng.range(0.9, 1.3);
        scene.r0 = axis * angle;
        let r0 = Rotation3::new(scene.r0).into_inner();
        let target = V3::new(0.0, 0.0, rng.range(1.0, 3.0));
        scene.b0 = target - r0 * target;
        // The plane through the target, facing halfway between the two optical axes.
        let initial_axis = r0.transpose() * V3::z();
        // Not exactly halfway: the symmetric plane makes G0 a homology, which a pure
        // translation explains as well.
        let tilt = V3::new(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2), 0.0);
        scene.normal = (V3::z() + initial_axis + tilt).normalize();
        scene.distance = scene.normal.dot(&target);
        let k_inv = scene.k_inv();
        let inside = |p: [f64; 2], by: f64| {
            p[0] > by && p[0] < scene.width - by && p[1] > by && p[1] < scene.height - by
        };
        let mut xs = Vec::with_capacity(points);
        for i in 0..points {
            let px = V3::new(
                rng.range(0.1, 0.9) * scene.width,
                rng.range(0.1, 0.9) * scene.height,
                1.0,
            );
            let ray = k_inv * px;
            let depth = scene.distance / scene.normal.dot(&ray);
            let off = if coplanar || i < 4 {
                1.0
            } else {
                rng.range(0.85, 1.15)
            };
            xs.push(ray * depth * off);
        }
        let ok = scene.distance > 0.0
            && xs.iter().all(|x| {
                x.z > 0.0
                    && inside(scene.project(x, 0.0), MARGIN + 1.0)
                    && (0..=100).all(|i| {
                        let t = i as f64 / 100.0;
                        (scene.rotation_at(t) * x + scene.translation_at(t)).z > 0.2 * x.z
                    })
            });
        let leaves = ok
            && xs
                .iter()
                .any(|x| (0..=400).any(|i| !inside(scene.project(x, i as f64 / 400.0), MARGIN)));
        if leaves {
            return (scene, xs);
        }
    }
}

#[test]
fn constrained_paths_keep_every_point_in_view_and_are_imaged_exactly() {
    let mut rng = Rng::new(22);
    let mut ratios = Vec::new();
    for case in 0..30 {
        let points = 4 + case % 17;
        let coplanar = case % 2 == 0 || points < 8;
        let (scene, xs) = leaving_scene(&mut rng, points, coplanar);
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
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 6, 0);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let size = [scene.width, scene.height];
    let mut plan = plan_of(&scene, &xs, &k).unwrap();
    let times = Times::evenly(21).unwrap();
    let before = plan.trajectories(&times, None, Some(size)).unwrap();
    let margin = before.visibility.as_ref().unwrap().min_margin_px;
    // The scene's points lie 10 % inside the desired image; a generous margin that the
    // path keeps leaves it alone, one wider than the desired image allows is refused.
    let small = (0.5 * margin).max(0.0);
    match plan.keep_in_view(&k, size, small, Deadline::NONE) {
        Ok(found) if !found.active => {
            assert_eq!(plan.trajectories(&times, None, Some(size)).unwrap(), before);
        }
        Ok(found) => panic!("active on a path in view: {found:?}"),
        Err(e) => panic!("{e}"),
    }
    let wide = 0.11 * size[0].min(size[1]).max(1.0) + size[0].max(size[1]) * 0.1;
    let err = plan
        .keep_in_view(&k, size, wide, Deadline::NONE)
        .unwrap_err();
    assert!(
        matches!(&err, GeometryError::Invalid { field, .. } if field == "keep_in_view"),
        "{err}"
    );
}

#[test]
fn an_exit_between_two_samples_is_caught() {
    let mut rng = Rng::new(99);
    let (scene, xs) = leaving_scene(&mut rng, 6, true);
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

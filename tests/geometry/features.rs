//! Feature trajectories against projected ground truth.

use crate::support::scene::{matches, plane_through, Class, Rng, Scene, V3};
use nalgebra::Vector2;
use servopath::geometry::features::{self, FeatureInput, InlierThreshold, Plane, Source};
use servopath::geometry::{Intrinsics, Motion, Times, INLINE_POINTS};

const SCENES: usize = 30;

fn input<'a>(
    initial: &'a [Vector2<f64>],
    desired: &'a [Vector2<f64>],
    k: Option<&'a Intrinsics>,
) -> FeatureInput<'a> {
    FeatureInput {
        k,
        ..FeatureInput::of_matches(initial, desired)
    }
}

/// Image points, one per 3-D point.
type Points = Vec<Vector2<f64>>;

/// One ground-truth case: a visible scene of `class`, `coplanar` points on its plane and
/// `off_plane` off it, their projections in the initial and desired images, and K.
fn case(
    rng: &mut Rng,
    class: Class,
    coplanar: usize,
    off_plane: usize,
) -> (Scene, Vec<V3>, Points, Points, Intrinsics) {
    let scene = Scene::visible(rng, class);
    let xs = scene.points(rng, coplanar, off_plane);
    let (initial, desired) = matches(&scene, &xs);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    (scene, xs, initial, desired, k)
}

/// s*(t) within `px` of the projected truth at 11 samples, velocities within 1e-4 relative.
fn check_against_truth(
    scene: &Scene,
    xs: &[V3],
    plan: &features::FeaturePlan,
    only: Option<&[bool]>,
    px: f64,
) -> f64 {
    let times = Times::evenly(11).unwrap();
    let tr = plan.trajectories(&times, None, None).unwrap();
    let mut worst: f64 = 0.0;
    for (k, t) in times.iter().enumerate() {
        for (i, x) in xs.iter().enumerate() {
            if only.is_some_and(|m| !m[i]) {
                continue;
            }
            let truth = scene.project(x, t);
            let got = tr.sample_points(k)[i];
            let e = ((got[0] - truth[0]).powi(2) + (got[1] - truth[1]).powi(2)).sqrt();
            worst = worst.max(e);
            assert!(e < px, "point {i} at t = {t}: {e:e} px");
            let rate = scene.project_rate(x, t);
            let v = tr.sample_velocities(k)[i];
            let dv = ((v[0] - rate[0]).powi(2) + (v[1] - rate[1]).powi(2)).sqrt();
            let size = (rate[0].hypot(rate[1])).max(1.0);
            assert!(dv / size < 1e-4, "velocity of point {i} at t = {t}: {dv:e}");
        }
    }
    worst
}

fn check_beta(scene: &Scene, xs: &[V3], plan: &features::FeaturePlan, plane: (V3, f64)) {
    let (n, d) = plane;
    let e_phys = scene.k * scene.b0 / d;
    for (i, x) in xs.iter().enumerate() {
        let physical = e_phys * ((d - n.dot(x)) / x.z);
        let got = plan.epipole.unwrap_or_else(V3::zeros) * plan.beta[i];
        assert!(
            (got - physical).norm() < 1e-6 * e_phys.norm().max(1.0),
            "β e0 of point {i}: {got:?} vs {physical:?}"
        );
    }
}

#[test]
fn coplanar_general_motion_with_g0_estimated() {
    let mut rng = Rng::new(21);
    for _ in 0..SCENES {
        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 12, 0);
        let mut inp = input(&initial, &desired, Some(&k));
        inp.normal_hint = Some(scene.normal + V3::new(0.01, 0.0, -0.005));
        let plan = features::plan(&inp).unwrap();
        assert_eq!(plan.plane, Plane::Coplanar);
        assert_eq!(plan.g0_source, Source::Estimated);
        assert_eq!(plan.path.motion(), Motion::General);
        assert!(plan.beta.iter().all(|b| *b == 0.0));
        assert!(plan.residual_px.iter().all(|r| *r < 1e-6));
        check_against_truth(&scene, &xs, &plan, None, 1e-6);
        check_beta(&scene, &xs, &plan, (scene.normal, scene.distance));
    }
}

#[test]
fn non_coplanar_with_g0_and_epipole_given() {
    let mut rng = Rng::new(22);
    for _ in 0..SCENES {
        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 4, 8);
        // G0 and the epipole at any scale and sign: β follows the epipole's.
        for (g0_scale, e_scale) in [(-2.0, 0.37), (1e250, -1e80), (-1e-250, 1e-80)] {
            let mut inp = input(&initial, &desired, Some(&k));
            inp.g0 = Some(scene.collineation_at(0.0) * g0_scale);
            inp.epipole = Some(scene.epipole() * e_scale);
            let plan = features::plan(&inp).unwrap();
            assert_eq!(plan.plane, Plane::Given);
            assert_eq!(plan.epipole_source, Some(Source::Given));
            assert!(matches!(
                plan.path.decomposition().unwrap().reason.as_str(),
                "epipole" | "unique"
            ));
            check_against_truth(&scene, &xs, &plan, None, 1e-6);
            check_beta(&scene, &xs, &plan, (scene.normal, scene.distance));
        }
        // An epipole too far from 1 to square is refused, saying so (not "zero").
        let mut inp = input(&initial, &desired, Some(&k));
        inp.epipole = Some(scene.epipole() * 1e-200);
        let err = features::plan(&inp).unwrap_err();
        assert_eq!(err.field(), "epipole");
        assert!(err.message().contains("another scale"), "{err}");
    }
}

#[test]
fn non_coplanar_with_neither_given() {
    let mut rng = Rng::new(23);
    for _ in 0..SCENES {
        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 0, 12);
        let plan = features::plan(&input(&initial, &desired, Some(&k))).unwrap();
        let Plane::Virtual(three) = plan.plane else {
            panic!("expected a virtual plane, got {:?}", plan.plane)
        };
        assert_eq!(plan.epipole_source, Some(Source::Estimated));
        assert!(matches!(
            plan.path.decomposition().unwrap().reason.as_str(),
            "epipole" | "unique"
        ));
        check_against_truth(&scene, &xs, &plan, None, 1e-6);
        check_beta(
            &scene,
            &xs,
            &plan,
            plane_through(&xs[three[0]], &xs[three[1]], &xs[three[2]]),
        );
    }
}

/// The working arrays hold `INLINE_POINTS` points on the stack and spill to the heap past
/// that: the plan is the truth on either side of the edge, and a duplicate is found
/// wherever it sits.
#[test]
fn as_many_points_as_the_stack_arrays_hold_and_more() {
    let mut rng = Rng::new(29);
    for n in [
        INLINE_POINTS - 1,
        INLINE_POINTS,
        INLINE_POINTS + 1,
        3 * INLINE_POINTS,
    ] {
        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, n, 0);
        let plan = features::plan(&input(&initial, &desired, Some(&k))).unwrap();
        assert_eq!(plan.plane, Plane::Coplanar, "{n} points");
        assert_eq!(plan.beta.len(), n);
        check_against_truth(&scene, &xs, &plan, None, 1e-6);

        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 0, n);
        let plan = features::plan(&input(&initial, &desired, Some(&k))).unwrap();
        assert!(matches!(plan.plane, Plane::Virtual(_)), "{n} points");
        check_against_truth(&scene, &xs, &plan, None, 1e-6);

        let mut twice = desired.clone();
        twice[n - 1] = twice[n - 2];
        let err = features::plan(&input(&initial, &twice, Some(&k))).unwrap_err();
        assert!(
            err.message()
                .contains(&format!("points[{}] and points[{}]", n - 2, n - 1)),
            "{n} points: {err}"
        );
    }
}

#[test]
fn pure_rotation_without_k() {
    let mut rng = Rng::new(24);
    for _ in 0..SCENES {
        let (scene, xs, initial, desired, _) = case(&mut rng, Class::Rotation, 3, 7);
        let plan = features::plan(&input(&initial, &desired, None)).unwrap();
        assert_eq!(plan.path.motion(), Motion::Rotation);
        assert_eq!(
            plan.plane,
            Plane::Coplanar,
            "a rotation maps every point by one homography"
        );
        assert!(plan.epipole.is_none());
        check_against_truth(&scene, &xs, &plan, None, 1e-6);
    }
}

#[test]
fn pure_translation_without_k() {
    let mut rng = Rng::new(25);
    for _ in 0..SCENES {
        let (scene, xs, initial, desired, _) = case(&mut rng, Class::Translation, 2, 10);
        let plan = features::plan(&input(&initial, &desired, None)).unwrap();
        assert_eq!(plan.path.motion(), Motion::Translation);
        let Plane::Virtual(three) = plan.plane else {
            panic!("expected a virtual plane")
        };
        check_against_truth(&scene, &xs, &plan, None, 1e-6);
        check_beta(
            &scene,
            &xs,
            &plan,
            plane_through(&xs[three[0]], &xs[three[1]], &xs[three[2]]),
        );
    }
}

#[test]
fn gaussian_noise_half_a_pixel_on_twenty_points() {
    let mut rng = Rng::new(26);
    let mut worst_overall: f64 = 0.0;
    let mut mid: Vec<f64> = Vec::new();
    for _ in 0..SCENES {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 20, 0);
        let (mut initial, mut desired) = matches(&scene, &xs);
        for p in initial.iter_mut().chain(desired.iter_mut()) {
            *p += Vector2::new(0.5 * rng.gauss(), 0.5 * rng.gauss());
        }
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut inp = input(&initial, &desired, Some(&k));
        inp.normal_hint = Some(scene.normal);
        // Noise in both images puts transfer errors above the 1 px default.
        inp.coplanar_tolerance_px = Some(5.0);
        let plan = features::plan(&inp).unwrap();
        assert_eq!(plan.plane, Plane::Coplanar);
        let times = Times::evenly(11).unwrap();
        let tr = plan.trajectories(&times, None, None).unwrap();
        for i in 0..xs.len() {
            let first = tr.sample_points(0)[i];
            let d0 = (first[0] - initial[i].x).hypot(first[1] - initial[i].y);
            assert!(
                (d0 - plan.residual_px[i]).abs() < 1e-9,
                "first sample within the residual"
            );
            assert_eq!(
                tr.sample_points(10)[i],
                [desired[i].x, desired[i].y],
                "last sample is the desired point"
            );
        }
        for (k, t) in times.iter().enumerate() {
            for (i, x) in xs.iter().enumerate() {
                let truth = scene.project(x, t);
                let got = tr.sample_points(k)[i];
                let e = (got[0] - truth[0]).hypot(got[1] - truth[1]);
                worst_overall = worst_overall.max(e);
                if k == 5 {
                    mid.push(e);
                }
            }
        }
    }
    mid.sort_by(f64::total_cmp);
    let median = mid[mid.len() / 2];
    let mid_max = mid[mid.len() - 1];
    println!(
        "noise σ = 0.5 px, 20 coplanar points, {SCENES} scenes: deviation from the noise-free truth at t = 0.5 \
         median {median:.3} px, max {mid_max:.3} px; worst over all samples {worst_overall:.3} px"
    );
    assert!(median < 1.0, "median mid-path deviation {median} px");
    assert!(mid_max < 4.0, "max mid-path deviation {mid_max} px");
    assert!(worst_overall < 4.0, "worst deviation {worst_overall} px");
}

#[test]
fn gross_outliers_are_flagged_with_robust_estimation() {
    let mut rng = Rng::new(27);
    for _ in 0..SCENES {
        let (scene, xs, mut initial, desired, k) = case(&mut rng, Class::General, 24, 0);
        let outliers: Vec<usize> = (0..xs.len()).filter(|i| i % 5 == 2).collect();
        assert!(outliers.len() * 5 >= xs.len() - 4, "20 % outliers");
        for &i in &outliers {
            let angle = rng.range(0.0, std::f64::consts::TAU);
            initial[i] += Vector2::new(angle.cos(), angle.sin()) * rng.range(20.0, 100.0);
        }
        let mut inp = input(&initial, &desired, Some(&k));
        inp.normal_hint = Some(scene.normal);
        inp.robust = Some(InlierThreshold::Pixels(2.0));
        let plan = features::plan(&inp).unwrap();
        for i in 0..xs.len() {
            assert_eq!(plan.inliers[i], !outliers.contains(&i), "point {i}");
        }
        let mask = plan.inliers.clone();
        check_against_truth(&scene, &xs, &plan, Some(&mask), 1e-6);
    }
}

#[test]
fn degenerate_inputs_are_refused_clearly() {
    let p = |x: f64, y: f64| Vector2::new(x, y);
    let line: Vec<_> = (0..6)
        .map(|i| p(10.0 * i as f64, 5.0 * i as f64 + 1.0))
        .collect();
    let other: Vec<_> = (0..6)
        .map(|i| p(3.0 * i as f64, 2.0 * (i * i) as f64))
        .collect();
    let err = features::plan(&input(&other, &line, None)).unwrap_err();
    assert!(err.message().contains("collinear"), "{err}");
    let few = [p(0.0, 0.0), p(1.0, 0.0), p(0.0, 1.0)];
    assert!(features::plan(&input(&few, &few, None)).is_err());
    let mut dup = vec![
        p(0.0, 0.0),
        p(100.0, 0.0),
        p(0.0, 100.0),
        p(100.0, 100.0),
        p(50.0, 30.0),
    ];
    dup.push(dup[1]);
    let err = features::plan(&input(&dup, &dup, None)).unwrap_err();
    assert!(err.message().contains("points[1] and points[5]"), "{err}");
    let nan = [
        p(0.0, 0.0),
        p(100.0, 0.0),
        p(0.0, f64::NAN),
        p(100.0, 100.0),
    ];
    assert_eq!(
        features::plan(&input(&nan, &nan, None))
            .unwrap_err()
            .field(),
        "points[2]"
    );
}

#[test]
fn leaving_the_image_is_reported() {
    let mut rng = Rng::new(28);
    let (scene, xs, initial, desired, _) = case(&mut rng, Class::Rotation, 8, 0);
    let plan = features::plan(&input(&initial, &desired, None)).unwrap();
    let times = Times::evenly(101).unwrap();
    // A small window around the image centre: some points must leave it.
    let size = [scene.width * 0.5, scene.height * 0.5];
    let tr = plan.trajectories(&times, None, Some(size)).unwrap();
    let vis = tr.visibility.clone().unwrap();
    let mut expected = Vec::new();
    for i in 0..xs.len() {
        let first_out = times.iter().enumerate().find(|(k, _)| {
            let [x, y] = tr.sample_points(*k)[i];
            x < 0.0 || y < 0.0 || x > size[0] || y > size[1]
        });
        if let Some((_, t)) = first_out {
            expected.push((features::Feature::Point(i), t));
        }
    }
    assert!(!expected.is_empty());
    assert_eq!(vis.exits, expected);
    assert!(!vis.inside && vis.min_margin_px < 0.0);
    let full = plan
        .trajectories(&times, Some(2.0), Some([1e6, 1e6]))
        .unwrap();
    let v = full.visibility.unwrap();
    assert!(v.inside || v.min_margin_px < 0.0);
    let unit = plan.trajectories(&times, None, None).unwrap();
    assert!(
        (full.velocities[50][0] * 2.0 - unit.velocities[50][0]).abs()
            < 1e-9 * unit.velocities[50][0].abs().max(1.0)
    );
}

#[test]
fn gross_outliers_on_a_non_coplanar_target_are_flagged() {
    let mut rng = Rng::new(29);
    for _ in 0..10 {
        let (scene, xs, mut initial, desired, k) = case(&mut rng, Class::General, 0, 30);
        let outliers: Vec<usize> = (0..xs.len()).filter(|i| i % 5 == 3).collect();
        // Displaced across the point's epipolar line: a point moved along it is consistent
        // with the two-view geometry (β absorbs it as another depth) and no method can flag it.
        let e = scene.epipole();
        for &i in &outliers {
            let along =
                Vector2::new(initial[i].x * e.z - e.x, initial[i].y * e.z - e.y).normalize();
            let across = Vector2::new(-along.y, along.x);
            let sign = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
            initial[i] += across * (sign * rng.range(20.0, 100.0));
        }
        let mut inp = input(&initial, &desired, Some(&k));
        inp.robust = Some(InlierThreshold::Pixels(1.0));
        let plan = features::plan(&inp).unwrap();
        assert!(matches!(plan.plane, Plane::Virtual(_)));
        for i in 0..xs.len() {
            assert_eq!(plan.inliers[i], !outliers.contains(&i), "point {i}");
        }
        let mask = plan.inliers.clone();
        check_against_truth(&scene, &xs, &plan, Some(&mask), 1e-6);
    }
}

/// docs/MATH.md, eq. (26): the printed β takes its sign from the first components of two
/// cross products, which vanish together for a point on the epipole's image row. There,
/// a hundredth of a pixel of noise decides the printed sign; least squares over all
/// components (the service's β) keeps it.
#[test]
fn printed_eq26_loses_the_sign_of_beta_on_the_epipoles_row() {
    use servopath::geometry::path::paper;
    let mut rng = Rng::new(26_26);
    let (mut printed_wrong, mut ls_wrong, mut draws) = (0, 0, 0);
    let mut scenes = 0;
    while scenes < 10 {
        let scene = Scene::visible(&mut rng, Class::General);
        let e = scene.epipole();
        let row = e.y / e.z;
        if !(row > 0.0 && row < scene.height) {
            continue; // the epipole's row is not in the image
        }
        // Points seen on the epipole's row in the initial image, off the plane and in
        // front of both cameras.
        let r0 = scene.r0_matrix();
        let mut xs: Vec<V3> = scene.points(&mut rng, 4, 0);
        while xs.len() < 8 {
            let x0 = V3::new(rng.range(0.2, 0.8) * scene.width, row, 1.0);
            let depth = rng.range(0.6, 1.4) * scene.distance;
            let in_initial = scene.k.try_inverse().unwrap() * x0 * depth;
            let x = r0.transpose() * (in_initial - scene.b0);
            let off_plane = (scene.distance - scene.normal.dot(&x)).abs() > 0.05 * scene.distance;
            if x.z > 0.2 * scene.distance && scene.normal.dot(&x) > 0.0 && off_plane {
                xs.push(x);
            }
        }
        scenes += 1;
        let g_initial = scene.collineation_at(0.0);
        let (initial, desired) = matches(&scene, &xs);
        for _ in 0..10 {
            draws += 1;
            let noisy: Points = initial
                .iter()
                .map(|p| p + Vector2::new(rng.gauss(), rng.gauss()) * 0.01)
                .collect();
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let mut inp = input(&noisy, &desired, Some(&k));
            inp.g0 = Some(g_initial);
            inp.epipole = Some(e);
            let plan = features::plan(&inp).unwrap();
            for i in 4..xs.len() {
                let truth = (scene.distance - scene.normal.dot(&xs[i])) / xs[i].z;
                let d = desired[i];
                let x0 = noisy[i];
                let printed = paper::eq26_beta(
                    &g_initial,
                    &e,
                    &V3::new(d.x, d.y, 1.0),
                    &V3::new(x0.x, x0.y, 1.0),
                );
                printed_wrong += (printed.signum() != truth.signum()) as usize;
                let ls = plan.beta[i] * (plan.epipole.unwrap().norm() / e.norm());
                ls_wrong += (ls.signum() != truth.signum()) as usize;
            }
        }
    }
    let points = draws * 4;
    println!(
        "eq. (26) as printed: wrong sign {printed_wrong} of {points}; least squares {ls_wrong}"
    );
    assert!(
        printed_wrong >= points / 5,
        "printed eq. (26) had the wrong sign {printed_wrong} times of {points}"
    );
    assert_eq!(
        ls_wrong, 0,
        "least squares had the wrong sign {ls_wrong} times"
    );
}

/// A detector's matches as they come: keypoints repeated at one position (SIFT gives one
/// per dominant orientation). Under `robust`, an exact repeat of a match (both positions)
/// is merged into it for the estimation and reported as it is; a repeated position with
/// another partner is kept and judged as any match (here a mismatch: an outlier). The
/// plan is the one without the repeats; without `robust` a repeat stays a 422.
#[test]
fn duplicates_under_robust_are_merged_or_judged() {
    let mut rng = Rng::new(31);
    for _ in 0..SCENES {
        let (scene, mut xs, mut initial, mut desired, k) = case(&mut rng, Class::General, 24, 0);
        let truth = xs.len();
        for j in 0..6 {
            initial.push(initial[j]);
            desired.push(desired[j]);
            xs.push(xs[j]);
        }
        for j in 6..9 {
            let angle = rng.range(0.0, std::f64::consts::TAU);
            initial.push(initial[j] + Vector2::new(angle.cos(), angle.sin()) * 30.0);
            desired.push(desired[j]);
            xs.push(xs[j]);
        }
        let mut inp = input(&initial, &desired, Some(&k));
        inp.normal_hint = Some(scene.normal);
        let refused = features::plan(&inp).unwrap_err();
        assert!(
            refused.message().contains("remove the duplicate"),
            "{refused}"
        );
        for threshold in [InlierThreshold::FromNoise, InlierThreshold::Pixels(2.0)] {
            inp.robust = Some(threshold);
            let plan = features::plan(&inp).unwrap();
            assert_eq!(plan.inliers.len(), truth + 9);
            assert_eq!(plan.robust.unwrap().merged, 6);
            for j in 0..truth + 9 {
                assert_eq!(plan.inliers[j], j < truth + 6, "match {j}");
            }
            let mask = plan.inliers.clone();
            check_against_truth(&scene, &xs, &plan, Some(&mask), 1e-6);
            let times = Times::evenly(5).unwrap();
            let tr = plan.trajectories(&times, None, None).unwrap();
            for k in 0..5 {
                for j in 0..6 {
                    assert_eq!(tr.sample_points(k)[truth + j], tr.sample_points(k)[j]);
                }
            }
        }
    }
}

#[test]
fn five_to_seven_points_off_the_plane_with_k_are_planned_without_an_epipole() {
    use servopath::geometry::Warning;
    let mut rng = Rng::new(29);
    for n in [5, 6, 7] {
        let (mut exact, mut ambiguous, mut planar) = (0, 0, 0usize);
        for _ in 0..SCENES {
            let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 0, n);
            // Exact data: the tracker's noise is nil, so any parallax says "not a plane".
            let mut inp = input(&initial, &desired, Some(&k));
            inp.noise_px = Some(1e-3);
            let plan = features::plan(&inp).unwrap();
            if !matches!(plan.plane, Plane::Virtual(_)) {
                planar += 1;
                continue;
            }
            assert_eq!(plan.epipole_source, Some(Source::Estimated));
            let several = plan
                .warnings
                .iter()
                .any(|w| matches!(w, Warning::AmbiguousRelativePose { .. }));
            if several {
                assert_eq!(n, 5, "an ambiguous pose from {n} matches");
                ambiguous += 1;
                continue;
            }
            check_against_truth(&scene, &xs, &plan, None, 1e-6);
            exact += 1;
        }
        // Near-planar fives often fit two poses (the plane's two decompositions).
        assert_eq!(planar, 0, "n = {n}: judged planar on exact data");
        assert_eq!(exact + ambiguous, SCENES);
        assert!(
            exact >= if n == 5 { 5 } else { SCENES },
            "n = {n}: {exact} exact"
        );
    }
}

/// A virtual plane through three points that passes between the two camera centres:
/// det G0 then has the other sign than G0's scale, and the plane's normal is not the
/// target's (`normal_hint`). Exact data, K known: planned to the truth.
#[test]
fn a_virtual_plane_between_the_cameras_is_planned_to_the_truth() {
    let mut rng = Rng::new(31);
    let mut planned = 0;
    for _ in 0..200 {
        if planned == 10 {
            break;
        }
        let (scene, xs, initial, desired, k) = case(&mut rng, Class::General, 0, 12);
        // The initial camera's centre in the desired frame: X0 = R0 X* + b0 = 0.
        let c0 = -(scene.rotation_at(0.0).transpose() * scene.b0);
        let side = |m: &V3, a: &V3, c: &V3| m.dot(&(c - a)).signum();
        let mut between = None;
        'search: for a in 0..12 {
            for b in a + 1..12 {
                for c in b + 1..12 {
                    let m = (xs[b] - xs[a]).cross(&(xs[c] - xs[a]));
                    if side(&m, &xs[a], &V3::zeros()) != side(&m, &xs[a], &c0) {
                        between = Some([a, b, c]);
                        break 'search;
                    }
                }
            }
        }
        let Some(three) = between else { continue };
        planned += 1;
        let mut inp = input(&initial, &desired, Some(&k));
        inp.plane_points = Some(three);
        inp.noise_px = Some(1e-3);
        inp.normal_hint = Some(scene.normal);
        let plan = features::plan(&inp).unwrap();
        assert_eq!(plan.plane, Plane::Virtual(three));
        check_against_truth(&scene, &xs, &plan, None, 1e-6);
    }
    assert!(planned >= 5, "only {planned} scenes with such a plane");
}

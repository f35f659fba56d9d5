//! Line features against projected ground truth: 3-D lines on the target's plane and off
//! it, each seen in the initial image at other points of the 3-D line than in the desired
//! one, planned into (ρ, θ) and compared with the projected 3-D line at 101 samples.

use crate::support::scene::{derivative, leaving_view, matches, Class, Rng, Scene, V3};
use nalgebra::Vector2;
use servopath::geometry::estimation::lines::LineMatch;
use servopath::geometry::features::{self, FeatureInput, FeaturePlan, Plane};
use servopath::geometry::{Deadline, Intrinsics, MotionRequest, Times};

const SCENES: usize = 20;

/// A 3-D line by two of its points in F*.
type Line3 = (V3, V3);

/// The point at `s` along the line.
fn along(l: &Line3, s: f64) -> V3 {
    l.0 + (l.1 - l.0) * s
}

/// The image line of a 3-D line: its desired points at s = 0 and 1, its initial ones
/// elsewhere on the line (s = 0.2 and 0.85), so that no point corresponds.
fn line_match(scene: &Scene, l: &Line3) -> LineMatch {
    let px = |s: f64, t: f64| {
        let [x, y] = scene.project(&along(l, s), t);
        Vector2::new(x, y)
    };
    LineMatch::new(
        [px(0.2, 0.0), px(0.85, 0.0)],
        [px(0.0, 1.0), px(1.0, 1.0)],
        0,
    )
    .unwrap()
}

/// 3-D lines through pairs of the scene's points (on the plane or off it).
fn lines_3d(scene: &Scene, rng: &mut Rng, count: usize, on_plane: bool) -> Vec<Line3> {
    let xs = if on_plane {
        scene.points(rng, 2 * count, 0)
    } else {
        scene.points(rng, 0, 2 * count)
    };
    xs.chunks(2).map(|p| (p[0], p[1])).collect()
}

fn input<'a>(
    initial: &'a [Vector2<f64>],
    desired: &'a [Vector2<f64>],
    lines: &'a [LineMatch],
    k: &'a Intrinsics,
) -> FeatureInput<'a> {
    FeatureInput {
        lines,
        k: Some(k),
        ..FeatureInput::of_matches(initial, desired)
    }
}

/// (ρ, θ) of the true line at t, in the orientation of `near` (the returned θ).
fn truth_polar(scene: &Scene, l: &Line3, t: f64, near: f64) -> V3 {
    let (p, q) = (scene.project(&l.0, t), scene.project(&l.1, t));
    let (a, b, c) = (p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]);
    let n = a.hypot(b);
    let s = if a * near.cos() + b * near.sin() >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let turned = (s * b).atan2(s * a) - near;
    let theta = near + turned - std::f64::consts::TAU * (turned / std::f64::consts::TAU).round();
    V3::new(-s * c / n, theta, 0.0)
}

/// Every returned line within 1e-6 px of the projected 3-D line at 101 samples (the
/// distances of two projected points of it), θ continuous, ρ(0) ≥ 0, and (ρ̇, θ̇) the
/// truth's derivative to 1e-5 relative.
fn check_lines(scene: &Scene, lines: &[Line3], plan: &FeaturePlan) {
    let times = Times::evenly(101).unwrap();
    let tr = plan.trajectories(&times, None, None).unwrap();
    assert_eq!(tr.line_count, lines.len());
    for (k, t) in times.iter().enumerate() {
        for (j, l) in lines.iter().enumerate() {
            let [rho, theta] = tr.sample_lines(k)[j];
            if k == 0 {
                assert!(rho >= 0.0, "ρ(0) of line {j} is {rho}");
            } else {
                let before = tr.sample_lines(k - 1)[j][1];
                assert!(
                    (theta - before).abs() < 0.3,
                    "θ of line {j} jumps at t = {t}"
                );
            }
            for s in [-0.5, 0.5, 1.5] {
                let [x, y] = scene.project(&along(l, s), t);
                let d = x * theta.cos() + y * theta.sin() - rho;
                assert!(d.abs() < 1e-6, "line {j} at t = {t}: {d:e} px off");
            }
            let rate = derivative(|u| truth_polar(scene, l, u, theta), t);
            let [d_rho, d_theta] = tr.sample_line_velocities(k)[j];
            let scale_rho = rate.x.abs().max(1.0);
            let scale_theta = rate.y.abs().max(1e-3);
            assert!(
                (d_rho - rate.x).abs() < 1e-5 * scale_rho,
                "ρ̇ of line {j} at t = {t}: {d_rho} vs {}",
                rate.x
            );
            assert!(
                (d_theta - rate.y).abs() < 1e-5 * scale_theta,
                "θ̇ of line {j} at t = {t}: {d_theta} vs {}",
                rate.y
            );
        }
    }
}

#[test]
fn four_lines_alone_plan_a_planar_target() {
    let mut rng = Rng::new(3201);
    for _ in 0..SCENES {
        let scene = Scene::visible(&mut rng, Class::General);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let lines = lines_3d(&scene, &mut rng, 4, true);
        let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
        let mut inp = input(&[], &[], &matched, &k);
        inp.normal_hint = Some(scene.normal);
        let plan = features::plan(&inp).unwrap();
        assert_eq!(plan.plane, Plane::Coplanar);
        assert!(plan
            .lines
            .iter()
            .all(|l| l.residual_px < 1e-6 && l.beta == [0.0; 2]));
        check_lines(&scene, &lines, &plan);
    }
}

/// 3 points + 1 line, 1 point + 3 lines and 2 points + 3 lines: points and lines
/// together, each as the truth.
#[test]
fn points_and_lines_plan_a_planar_target() {
    let mut rng = Rng::new(3202);
    for case in 0..3 * SCENES {
        let (points, line_count) = [(3, 1), (1, 3), (2, 3)][case % 3];
        let scene = Scene::visible(&mut rng, Class::General);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let xs = scene.points(&mut rng, points, 0);
        let (initial, desired) = matches(&scene, &xs);
        let lines = lines_3d(&scene, &mut rng, line_count, true);
        let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
        let mut inp = input(&initial, &desired, &matched, &k);
        inp.normal_hint = Some(scene.normal);
        let plan = features::plan(&inp).unwrap();
        assert_eq!(plan.plane, Plane::Coplanar);
        check_lines(&scene, &lines, &plan);
        let times = Times::evenly(11).unwrap();
        let tr = plan.trajectories(&times, None, None).unwrap();
        for (s, t) in times.iter().enumerate() {
            for (i, x) in xs.iter().enumerate() {
                let (truth, got) = (scene.project(x, t), tr.sample_points(s)[i]);
                assert!((got[0] - truth[0]).hypot(got[1] - truth[1]) < 1e-6);
            }
        }
    }
}

#[test]
fn lines_off_the_plane_follow_their_points_beta() {
    let mut rng = Rng::new(3203);
    for _ in 0..SCENES {
        let scene = Scene::visible(&mut rng, Class::General);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let xs = scene.points(&mut rng, 0, 12);
        let (initial, desired) = matches(&scene, &xs);
        let lines = lines_3d(&scene, &mut rng, 4, false);
        let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
        // The epipole estimated from the points, then given: both exact.
        let plan = features::plan(&input(&initial, &desired, &matched, &k)).unwrap();
        assert!(matches!(plan.plane, Plane::Virtual(_)), "{:?}", plan.plane);
        assert!(plan.lines.iter().any(|l| l.beta[0].abs() > 1e-3));
        check_lines(&scene, &lines, &plan);
        let mut given = input(&initial, &desired, &matched, &k);
        given.g0 = Some(scene.collineation_at(0.0));
        given.epipole = Some(scene.epipole());
        let plan = features::plan(&given).unwrap();
        check_lines(&scene, &lines, &plan);
    }
}

#[test]
fn degenerate_line_sets_are_refused_by_name() {
    let mut rng = Rng::new(3204);
    let scene = Scene::visible(&mut rng, Class::General);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    // Three of four lines through one point of the plane.
    let xs = scene.points(&mut rng, 5, 0);
    let lines: Vec<Line3> = vec![
        (xs[0], xs[1]),
        (xs[0], xs[2]),
        (xs[0], xs[3]),
        (xs[3], xs[4]),
    ];
    let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
    let err = features::plan(&input(&[], &[], &matched, &k)).unwrap_err();
    assert_eq!(err.field(), "lines");
    assert!(
        err.message()
            .contains("lines[0], lines[1] and lines[2] meet in one point"),
        "{err}"
    );
    // 2 points and 2 lines: a family of homologies fits them.
    let (initial, desired) = matches(&scene, &xs[..2]);
    let err = features::plan(&input(&initial, &desired, &matched[2..], &k)).unwrap_err();
    assert!(
        err.message().contains("2 points and 2 lines never"),
        "{err}"
    );
    // Three lines are too few.
    let err = features::plan(&input(&[], &[], &matched[..3], &k)).unwrap_err();
    assert!(err.message().contains("at least 4 features"), "{err}");
    // A line by one point twice.
    let p = Vector2::new(100.0, 200.0);
    let err = LineMatch::new([p, p], [p, Vector2::new(3.0, 4.0)], 2).unwrap_err();
    assert_eq!(err.field(), "lines[2].initial");
}

/// The projection of X* from a pose (rotation vector, b/d*) of a returned path.
fn project_from(scene: &Scene, x: &V3, rotation: &V3, translation: &V3) -> [f64; 2] {
    let r = nalgebra::Rotation3::new(*rotation).into_inner();
    let p = scene.k * (r * x + translation * scene.distance);
    [p.x / p.z, p.y / p.z]
}

#[test]
fn keeping_the_target_in_view_keeps_the_lines_points_inside() {
    const MARGIN: f64 = 10.0;
    let mut rng = Rng::new(3205);
    let mut active = 0;
    for case in 0..8 {
        let (scene, xs) = leaving_view(&mut rng, MARGIN, 12, true);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        // Four points and four lines between the others (their ends at t = 1 the points').
        let (initial, desired) = matches(&scene, &xs[..4]);
        let lines: Vec<Line3> = xs[4..].chunks(2).map(|p| (p[0], p[1])).collect();
        let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
        let mut inp = input(&initial, &desired, &matched, &k);
        inp.motion = MotionRequest::General;
        inp.normal_hint = Some(scene.normal);
        let mut plan = features::plan(&inp).unwrap();
        let size = [scene.width, scene.height];
        let found = plan.keep_in_view(&k, size, MARGIN, Deadline::NONE).unwrap();
        let times = Times::evenly(101).unwrap();
        let tr = plan.trajectories(&times, None, Some(size)).unwrap();
        let segments = plan
            .line_segments_until(&times, None, Deadline::NONE)
            .unwrap();
        assert!(tr.visibility.as_ref().unwrap().inside, "case {case}");
        for (s, t) in times.iter().enumerate() {
            let pose = plan.camera_pose(t).unwrap();
            for (j, l) in lines.iter().enumerate() {
                let ends = segments[s * lines.len() + j];
                for p in ends {
                    let m = p[0].min(size[0] - p[0]).min(p[1]).min(size[1] - p[1]);
                    assert!(m >= MARGIN - 1e-6, "case {case} line {j} t {t}: {m}");
                }
                // The returned line is the image of the 3-D line from the returned pose.
                let [rho, theta] = tr.sample_lines(s)[j];
                for x in [l.0, l.1, along(l, 0.5)] {
                    let [px, py] = project_from(&scene, &x, &pose.rotation, &pose.translation);
                    let d = px * theta.cos() + py * theta.sin() - rho;
                    assert!(d.abs() < 1e-6, "case {case} line {j} t {t}: {d:e}");
                }
            }
        }
        active += usize::from(found.active);
    }
    // The scenes leave the image on their optimal paths: most need the constraint.
    assert!(active >= 4, "{active} of 8 constrained");
}

#[test]
fn robust_estimation_flags_a_wrong_line() {
    use servopath::geometry::features::InlierThreshold;
    let mut rng = Rng::new(3206);
    for case in 0..10 {
        let scene = Scene::visible(&mut rng, Class::General);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let lines = lines_3d(&scene, &mut rng, 6, true);
        let mut matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
        // Line 2's initial points swapped for line 4's: a wrong match.
        let wrong = line_match(&scene, &lines[4]);
        matched[2] = LineMatch::new(*wrong.initial(), *matched[2].desired(), 2).unwrap();
        // With fewer than 4 points (lines and points sampled together), and with 8 points.
        let xs = scene.points(&mut rng, 8, 0);
        for points in [0, 1, 8] {
            let (initial, desired) = matches(&scene, &xs[..points]);
            let mut inp = input(&initial, &desired, &matched, &k);
            inp.normal_hint = Some(scene.normal);
            inp.robust = Some(InlierThreshold::Pixels(2.0));
            let plan = features::plan(&inp).unwrap();
            let flags: Vec<bool> = plan.lines.iter().map(|l| l.inlier).collect();
            assert_eq!(
                flags,
                [true, true, false, true, true, true],
                "case {case}, {points} points"
            );
            let times = Times::evenly(11).unwrap();
            let tr = plan.trajectories(&times, None, None).unwrap();
            for (s, t) in times.iter().enumerate() {
                for (j, l) in lines.iter().enumerate().filter(|(j, _)| *j != 2) {
                    let [rho, theta] = tr.sample_lines(s)[j];
                    let [px, py] = scene.project(&along(l, 0.5), t);
                    let d = px * theta.cos() + py * theta.sin() - rho;
                    assert!(d.abs() < 1e-6, "case {case} line {j} t {t}: {d:e}");
                }
            }
        }
    }
}

/// The propagated covariance of (ρ, θ) against the spread of 400 noisy replans (σ = 0.5 px
/// on every given point): each entry within 25 %, mid-path.
#[test]
fn the_covariance_of_rho_theta_is_the_spread_of_noisy_plans() {
    use servopath::geometry::features::uncertainty::propagate;
    let mut rng = Rng::new(3207);
    let scene = Scene::visible(&mut rng, Class::General);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let xs = scene.points(&mut rng, 4, 0);
    let (initial, desired) = matches(&scene, &xs);
    let lines = lines_3d(&scene, &mut rng, 4, true);
    let matched: Vec<LineMatch> = lines.iter().map(|l| line_match(&scene, l)).collect();
    let mut inp = input(&initial, &desired, &matched, &k);
    inp.normal_hint = Some(scene.normal);
    let plan = features::plan(&inp).unwrap();
    let times = Times::from_list(vec![0.5]).unwrap();
    let sigma = 0.5;
    let u = propagate(&inp, &plan, &times, sigma, Deadline::NONE).unwrap();
    let trials = 400;
    let mut samples: Vec<Vec<[f64; 2]>> = vec![Vec::new(); 4];
    for _ in 0..trials {
        let mut noisy = |p: &Vector2<f64>| p + Vector2::new(rng.gauss(), rng.gauss()) * sigma;
        let ni: Vec<_> = initial.iter().map(&mut noisy).collect();
        let nd: Vec<_> = desired.iter().map(&mut noisy).collect();
        let nl: Vec<LineMatch> = matched
            .iter()
            .map(|l| {
                let i = l.initial().map(|p| noisy(&p));
                let d = l.desired().map(|p| noisy(&p));
                LineMatch::new(i, d, 0).unwrap()
            })
            .collect();
        let mut noisy_input = input(&ni, &nd, &nl, &k);
        noisy_input.normal_hint = Some(scene.normal);
        let p = features::plan(&noisy_input).unwrap();
        let tr = p.trajectories(&times, None, None).unwrap();
        for (j, s) in samples.iter_mut().enumerate() {
            s.push(tr.sample_lines(0)[j]);
        }
    }
    for (j, s) in samples.iter().enumerate() {
        let n = s.len() as f64;
        let mean = s
            .iter()
            .fold([0.0, 0.0], |m, v| [m[0] + v[0] / n, m[1] + v[1] / n]);
        let cov = s.iter().fold([0.0; 3], |c, v| {
            let (a, b) = (v[0] - mean[0], v[1] - mean[1]);
            [c[0] + a * a / n, c[1] + a * b / n, c[2] + b * b / n]
        });
        let got = u.line_covariances[j];
        for (e, (g, c)) in ["ρρ", "ρθ", "θθ"].iter().zip(got.iter().zip(&cov)) {
            // The cross term against the scale of the diagonal.
            let scale = if *e == "ρθ" {
                (got[0] * got[2]).sqrt()
            } else {
                g.abs()
            };
            assert!(
                (g - c).abs() < 0.25 * scale,
                "line {j} σ{e}: propagated {g:e}, spread {c:e}"
            );
        }
    }
}

//! The five-point essential matrix against the true relative pose.

use crate::support::scene::{matches, Class, Rng, Scene, V3};
use servopath::geometry::estimation::five_point::{calibrated_fundamental, essentials};
use servopath::geometry::estimation::{sampson_distance, Point};
use servopath::geometry::linalg::{Mat3, Vec3};

/// [t]× of a vector.
fn cross_matrix(t: &V3) -> Mat3 {
    Mat3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

/// The true E of a scene, x0ᵀ E x* = 0 with X0 = R0 X* + b0, unit norm.
fn true_essential(scene: &Scene) -> Mat3 {
    let e = cross_matrix(&scene.b0) * scene.rotation_at(0.0);
    e / e.norm()
}

/// Σ of the squared Sampson distances of the matches to a pixel F.
fn sampson_cost(f: &Mat3, desired: &[Point], initial: &[Point]) -> f64 {
    desired
        .iter()
        .zip(initial)
        .map(|(d, i)| sampson_distance(f, d, i).powi(2))
        .sum()
}

/// The distance between two essential matrices, up to sign.
fn sign_free(a: &Mat3, b: &Mat3) -> f64 {
    (a - b).norm().min((a + b).norm())
}

#[test]
fn five_exact_matches_give_the_true_essential_matrix_among_the_solutions() {
    let mut rng = Rng::new(5);
    let mut found = 0;
    for _ in 0..50 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 0, 5);
        let (initial, desired) = matches(&scene, &xs);
        let k_inv = scene.k_inv();
        let ray = |p: &nalgebra::Vector2<f64>| k_inv * Vec3::new(p.x, p.y, 1.0);
        let a: [Vec3; 5] = std::array::from_fn(|i| ray(&desired[i]));
        let b: [Vec3; 5] = std::array::from_fn(|i| ray(&initial[i]));
        let candidates = essentials(&a, &b);
        let truth = true_essential(&scene);
        for e in &candidates {
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (y.transpose() * e * x)[0].abs() < 1e-9 * x.norm() * y.norm(),
                    "a candidate that does not fit its five matches"
                );
            }
        }
        let best = candidates
            .iter()
            .map(|e| sign_free(e, &truth))
            .fold(f64::INFINITY, f64::min);
        // Up to the eigenvectors' rounding; the refinement then polishes the one chosen.
        if best < 1e-6 {
            found += 1;
        }
    }
    assert_eq!(found, 50, "the true E among the candidates in every scene");
}

#[test]
fn five_to_seven_exact_matches_give_the_true_calibrated_fundamental_matrix() {
    let mut rng = Rng::new(6);
    for n in [5, 6, 7] {
        let mut exact = 0;
        for _ in 0..40 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = scene.points(&mut rng, 0, n);
            let (initial, desired) = matches(&scene, &xs);
            let (f, ambiguous) =
                calibrated_fundamental(&desired, &initial, &scene.k, &scene.k_inv(), None).unwrap();
            let k_inv = scene.k_inv();
            let truth = k_inv.transpose() * true_essential(&scene) * k_inv;
            let d = sign_free(&f, &(truth / truth.norm()));
            if d < 1e-7 {
                exact += 1;
            } else {
                // Five matches may fit several poses with every point in front: said.
                assert!(
                    n == 5 && ambiguous > 1,
                    "n = {n}: F off by {d:.2e}, {ambiguous} valid"
                );
            }
        }
        // Six matches or more decide the pose; five did in 17 of these 40 scenes.
        assert!(
            exact >= if n == 5 { 10 } else { 40 },
            "n = {n}: {exact} of 40 exact"
        );
    }
}

/// The plane test's F from the robust loop's (`refine_calibrated`) is the one the fives
/// give (`calibrated_fundamental`): from the true pose moved by 0.01 in E's entries, on
/// 40 noisy non-coplanar matches (σ = 0.5 px), the refined F's Sampson cost is within
/// 0.1 % of the fives' in each of 20 scenes.
#[test]
fn the_robust_loops_calibrated_f_refined_is_the_fives() {
    use crate::noise::noisy;
    use servopath::geometry::estimation::five_point::refine_calibrated;
    let mut rng = Rng::new(7);
    for scene_no in 0..20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 0, 40);
        let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        let (k, k_inv) = (scene.k, scene.k_inv());
        let cost = |f: &Mat3| sampson_cost(f, &desired, &initial);
        let (fives, _) = calibrated_fundamental(&desired, &initial, &k, &k_inv, None).unwrap();
        let moved = true_essential(&scene) + Mat3::from_fn(|r, c| 0.01 * ((r + 2 * c) % 3) as f64);
        let start = k_inv.transpose() * moved * k_inv;
        let refined = refine_calibrated(&start, &desired, &initial, &k, &k_inv).unwrap();
        let (a, b) = (cost(&refined), cost(&fives));
        assert!(
            (a - b).abs() <= 1e-3 * b,
            "scene {scene_no}: {a:e} against {b:e}"
        );
    }
}

/// With few matches the 8-point F fits their noise, and the fives beside it must be all
/// of them: on 8 matches (3 on a plane, 5 off it) at σ = 1 px, the calibrated F started
/// from the 8-point F (as the pipeline calls it) has the Sampson cost of the fives alone
/// (every five of the 8) within 0.01 % in at least 299 of 300 scenes (all 300 seen; with 6
/// fives beside the start, 7 were 3–93 % above).
#[test]
fn few_matches_reach_the_pose_of_least_error() {
    use crate::noise::noisy;
    use servopath::geometry::estimation::fit_fundamental;
    let mut rng = Rng::new(8);
    let mut above = Vec::new();
    for scene_no in 0..300 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 3, 5);
        let (initial, desired) = noisy(&scene, &xs, 1.0, &mut rng);
        let (k, k_inv) = (scene.k, scene.k_inv());
        let cost = |f: &Mat3| sampson_cost(f, &desired, &initial);
        let start = fit_fundamental(&desired, &initial).ok().map(|(f, _)| f);
        let fit = |start: Option<&Mat3>| {
            calibrated_fundamental(&desired, &initial, &k, &k_inv, start)
                .map_or(f64::INFINITY, |(f, _)| cost(&f))
        };
        let (started, fives) = (fit(start.as_ref()), fit(None));
        if started > 1.0001 * fives {
            above.push((scene_no, started / fives));
        }
    }
    assert!(above.len() <= 1, "above the fives' cost: {above:?}");
}

/// Noise may leave the pose of least error in a basin the best-scored five does not start
/// in, with most points behind a camera at the end of its refinement: then every
/// candidate is refined. bench/noise.py's 3 + 5 off the plane at σ = 1 px, seed 12, scene
/// 51 (the one refusal of 800; the maximum-likelihood fit has 6 of 8 in front): a
/// calibrated F, a Sampson cost below 1 px² (0.87 seen; 8 matches at σ = 1 px leave 3
/// degrees of freedom, a cost of 3 px² in the mean). Refused before.
#[test]
fn few_noisy_matches_are_not_refused() {
    use servopath::geometry::estimation::fit_fundamental;
    let f = 612.6415423991692;
    let k = Mat3::new(f, 0.0, 320.0, 0.0, f, 240.0, 0.0, 0.0, 1.0);
    let k_inv = k.try_inverse().unwrap();
    let matches = [
        (
            314.37959628041847,
            217.24772776633426,
            149.45557882336388,
            210.31362383811492,
        ),
        (
            502.6572012507174,
            152.00513455562137,
            348.181345009068,
            153.30682378265817,
        ),
        (
            570.0831235042172,
            143.03941144656335,
            414.3381583820387,
            148.05480293576375,
        ),
        (
            510.15628676285337,
            407.17231507800443,
            266.2713920720846,
            406.25358157505286,
        ),
        (
            219.38551934158806,
            275.90217764560816,
            61.433551920484646,
            265.88213172033,
        ),
        (
            377.0716373057126,
            150.47047475556627,
            210.3283180020038,
            146.12097058994942,
        ),
        (
            491.32248029379014,
            167.78992160060608,
            302.73699254690604,
            173.5726737540835,
        ),
        (
            486.2769033767071,
            80.68790350927715,
            345.7484397130845,
            81.16129794548391,
        ),
    ];
    let desired: Vec<Point> = matches.iter().map(|m| Point::new(m.0, m.1)).collect();
    let initial: Vec<Point> = matches.iter().map(|m| Point::new(m.2, m.3)).collect();
    let start = fit_fundamental(&desired, &initial).ok().map(|(f, _)| f);
    let found = calibrated_fundamental(&desired, &initial, &k, &k_inv, start.as_ref());
    let (f, _) = found.expect("a calibrated F of 8 noisy matches");
    let cost = sampson_cost(&f, &desired, &initial);
    assert!(cost < 1.0, "cost {cost}");
}

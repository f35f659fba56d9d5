//! The optimal collineation path against a physical ground truth, and the printed
//! paper's errors (docs/MATH.md).

use crate::support::scene::{rel, Class, Rng, Scene, M3, V3};
use servopath::geometry::path::paper::{self, Printing};
use servopath::geometry::{
    classify, CollineationPath, GeometryError, InitialCollineation, Intrinsics, Motion,
    MotionRequest, SelectionHints,
};

const SCENES: usize = 100;
/// λ of G0 = λ G(0): any scale and sign, 1e250 and 1e-250 included, whose λ³ det G(0)
/// is beyond the range of a double (such a G0 was refused as singular before).
const SCALES: [f64; 7] = [1.0, -1.0, 3.7, -0.0042, -650.0, 1e250, -1e-250];

fn times() -> Vec<f64> {
    (0..=20).map(|i| i as f64 / 20.0).collect()
}

fn plan(scene: &Scene, lambda: f64, with_k: bool, hint: Option<V3>) -> CollineationPath {
    let g0 = InitialCollineation::new(scene.collineation_at(0.0) * lambda).expect("valid G0");
    let k = Intrinsics::new(scene.k, "k").expect("valid K");
    let hints = SelectionHints {
        normal: hint,
        ..Default::default()
    };
    CollineationPath::plan(&g0, MotionRequest::Auto, with_k.then_some(&k), &hints, 1e-6)
        .expect("plans")
}

fn check_path(scene: &Scene, path: &CollineationPath, lambda: f64, tol: f64) {
    assert!(
        ((path.scale() - lambda) / lambda).abs() < 1e-9,
        "λ {} vs {lambda}",
        path.scale()
    );
    for t in times() {
        let s = path.sample(t);
        let truth = scene.collineation_at(t);
        let e = rel(&s.g, &truth);
        assert!(e < tol, "G({t}) off by {e:e} (class {:?})", path.motion());
        let rate = scene.collineation_rate(t);
        let motion_scale = (scene.collineation_at(0.0) - M3::identity()).norm();
        let d = (s.g_dot - rate).norm() / rate.norm().max(motion_scale);
        assert!(d < 1e-6, "Ġ({t}) off by {d:e}");
    }
    assert_eq!(path.sample(1.0).g, M3::identity(), "G(1) = I exactly");
}

#[test]
fn rotation_scenes_match_truth_without_k() {
    let mut rng = Rng::new(1);
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::Rotation);
        for lambda in SCALES {
            let path = plan(&scene, lambda, false, None);
            assert_eq!(path.motion(), Motion::Rotation);
            assert!((path.rotation_angle() - scene.r0.norm()).abs() < 1e-9);
            assert!(path.epipole().is_none());
            check_path(&scene, &path, lambda, 1e-9);
        }
    }
}

#[test]
fn translation_scenes_match_truth_without_k() {
    let mut rng = Rng::new(2);
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::Translation);
        for lambda in SCALES {
            let path = plan(&scene, lambda, false, None);
            assert_eq!(path.motion(), Motion::Translation);
            assert_eq!(path.rotation_angle(), 0.0);
            check_path(&scene, &path, lambda, 1e-9);
        }
    }
}

#[test]
fn general_scenes_match_truth_and_decompose() {
    let mut rng = Rng::new(3);
    let mut ambiguous_without_hint = 0;
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::General);
        for lambda in SCALES {
            let path = plan(
                &scene,
                lambda,
                true,
                Some(scene.normal + V3::new(0.05, -0.05, 0.0)),
            );
            assert_eq!(path.motion(), Motion::General);
            let dec = path.decomposition().expect("general has a decomposition");
            let truth_b = scene.b0 / scene.distance;
            let is_truth = |c: &servopath::geometry::Candidate| {
                (c.rotation - scene.r0_matrix()).norm() < 1e-8
                    && (c.translation - truth_b).norm() < 1e-8
                    && (c.normal - scene.normal).norm() < 1e-8
            };
            assert!(
                dec.candidates.iter().any(is_truth),
                "truth among candidates"
            );
            assert!(is_truth(dec.chosen()), "hint selects the truth");
            assert_eq!(dec.reason.as_str(), "normal_hint");
            check_path(&scene, &path, lambda, 1e-9);
            let e = path.epipole().unwrap();
            assert!((e - scene.epipole()).norm() < 1e-7 * scene.epipole().norm().max(1.0));
            // Camera pose: R(t), b(t)/d*, centre.
            for t in [0.0, 0.3, 0.5, 1.0] {
                let pose = path.camera_pose(t).unwrap();
                let r = nalgebra::Rotation3::new(pose.rotation).into_inner();
                assert!((r - scene.rotation_at(t)).norm() < 1e-8);
                assert!(
                    (pose.translation - scene.translation_at(t) / scene.distance).norm() < 1e-8
                );
                let centre =
                    -(scene.rotation_at(t).transpose() * scene.translation_at(t)) / scene.distance;
                assert!((pose.centre - centre).norm() < 1e-8);
            }
            // Without the hint the truth is still a candidate; the choice may be ambiguous.
            let blind = plan(&scene, lambda, true, None);
            let d = blind.decomposition().unwrap();
            assert!(d.candidates.iter().any(is_truth));
            if d.ambiguous {
                ambiguous_without_hint += 1;
                assert_eq!(d.reason.as_str(), "closest_to_optical_axis");
                assert!(d.candidates.len() >= 2);
            }
        }
    }
    assert!(
        ambiguous_without_hint > 0,
        "the no-hint case must be reported as ambiguous"
    );
}

#[test]
fn unified_formula_agrees_with_propositions_1_and_2() {
    let mut rng = Rng::new(4);
    for _ in 0..SCENES {
        let rot = Scene::random(&mut rng, Class::Rotation);
        let g0 = rot.collineation_at(0.0) * -2.0;
        let path = plan(&rot, -2.0, false, None);
        for t in times() {
            let closed = paper::proposition1(&g0, t, Printing::Corrected).unwrap();
            // Relative, in coordinates where K is O(1) (D = diag(1, 1, f)).
            let d = M3::from_diagonal(&V3::new(1.0, 1.0, rot.k[(0, 0)]));
            let d_inv = d.try_inverse().unwrap();
            let (a, b) = (d * closed * d_inv, d * path.sample(t).g * d_inv);
            let e = rel(&a, &b);
            assert!(e < 1e-12, "Prop. 1 at {t}: {e:e}");
        }
        let tr = Scene::random(&mut rng, Class::Translation);
        let g0 = tr.collineation_at(0.0) * 5.0;
        let path = plan(&tr, 5.0, false, None);
        for t in times() {
            let closed = paper::proposition2(&g0, path.scale(), t);
            assert!(rel(&closed, &path.sample(t).g) < 1e-12, "Prop. 2 at {t}");
        }
    }
}

#[test]
fn printed_eq13_fails_the_truth_and_the_corrected_one_passes() {
    let mut rng = Rng::new(5);
    let mut printed_failures = 0;
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::Rotation);
        let g0 = scene.collineation_at(0.0) * 1.7;
        let mid = scene.collineation_at(0.5);
        let corrected = paper::proposition1(&g0, 0.5, Printing::Corrected).unwrap();
        assert!(rel(&corrected, &mid) < 1e-9);
        let angle = paper::eq13_angle(&g0, Printing::Corrected);
        assert!((angle - scene.r0.norm()).abs() < 1e-7);
        let printed = paper::proposition1(&g0, 0.5, Printing::AsPrinted).unwrap();
        if rel(&printed, &mid) > 1e-3 {
            printed_failures += 1;
        }
    }
    assert!(
        printed_failures >= SCENES * 9 / 10,
        "printed eq. (13) failed only {printed_failures} times"
    );
}

#[test]
fn printed_eq21_fails_the_truth_and_the_corrected_one_passes() {
    let mut rng = Rng::new(6);
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::General);
        let g_initial = scene.collineation_at(0.0);
        let phi0 = scene.k * (scene.b0 / scene.distance) * scene.normal.transpose() * scene.k_inv();
        let mid = scene.collineation_at(0.5);
        let ok = paper::proposition3(
            &g_initial,
            &phi0,
            &scene.k,
            &scene.r0,
            0.5,
            Printing::Corrected,
        )
        .unwrap();
        assert!(rel(&ok, &mid) < 1e-9);
        let bad = paper::proposition3(
            &g_initial,
            &phi0,
            &scene.k,
            &scene.r0,
            0.5,
            Printing::AsPrinted,
        )
        .unwrap();
        // Even up to scale the printed form is not the truth.
        let bad_n = bad / bad.determinant().cbrt();
        let mid_n = mid / mid.determinant().cbrt();
        assert!(
            rel(&bad_n, &mid_n) > 1e-3,
            "printed eq. (21) matched the truth"
        );
    }
}

#[test]
fn a_wrong_root_of_eq19_ends_right_and_is_wrong_in_between() {
    let mut rng = Rng::new(7);
    for _ in 0..SCENES {
        let scene = Scene::random(&mut rng, Class::Translation);
        let g0 = scene.collineation_at(0.0) * 2.5;
        let roots = paper::eq19_roots(&g0);
        assert_eq!(roots.len(), 3, "three real roots in a physical translation");
        let path = plan(&scene, 2.5, false, None);
        let mut wrong = 0;
        for alpha in roots {
            let mid = paper::proposition2(&g0, alpha, 0.5);
            let end = paper::proposition2(&g0, alpha, 1.0);
            assert!(rel(&end, &M3::identity()) < 1e-12, "every root ends at I");
            if (alpha - path.scale()).abs() < 1e-9 * alpha.abs() {
                assert!(rel(&mid, &scene.collineation_at(0.5)) < 1e-9);
            } else {
                wrong += 1;
                let mid_n = mid / mid.determinant().cbrt();
                let truth = scene.collineation_at(0.5);
                assert!(
                    rel(&mid_n, &(truth / truth.determinant().cbrt())) > 1e-4,
                    "wrong root gave the truth"
                );
            }
        }
        assert_eq!(wrong, 2);
    }
}

#[test]
fn translation_parallel_to_the_plane_is_a_translation() {
    let mut rng = Rng::new(8);
    for _ in 0..20 {
        let mut scene = Scene::random(&mut rng, Class::Translation);
        // b0 ⟂ n*: G0/α0 − I is nilpotent.
        scene.b0 -= scene.normal * scene.normal.dot(&scene.b0);
        let g0 = InitialCollineation::new(scene.collineation_at(0.0) * -3.0).unwrap();
        assert_eq!(classify(&g0, 1e-6), Some(Motion::Translation));
        let path = plan(&scene, -3.0, false, None);
        check_path(&scene, &path, -3.0, 1e-9);
    }
}

#[test]
fn identity_is_no_motion() {
    let g0 = InitialCollineation::new(M3::identity() * -4.0).unwrap();
    let path = CollineationPath::plan(
        &g0,
        MotionRequest::Auto,
        None,
        &SelectionHints::default(),
        1e-6,
    )
    .unwrap();
    assert_eq!(path.motion(), Motion::None);
    assert_eq!(path.scale(), -4.0);
    assert_eq!(path.sample(0.5).g, M3::identity());
}

#[test]
fn near_zero_and_near_pi_rotations() {
    let mut rng = Rng::new(9);
    for angle in [
        1e-7,
        1e-4,
        0.01,
        std::f64::consts::PI - 1e-3,
        std::f64::consts::PI - 1e-6,
    ] {
        let mut scene = Scene::random(&mut rng, Class::Rotation);
        scene.r0 = rng.unit_vector() * angle;
        let g0 = scene.collineation_at(0.0) * 2.0;
        let g0 = InitialCollineation::new(g0).unwrap();
        let path = CollineationPath::plan(
            &g0,
            MotionRequest::Rotation,
            None,
            &SelectionHints::default(),
            1e-6,
        )
        .expect("plans");
        let tol = if angle > 3.0 {
            1e-6 / (std::f64::consts::PI - angle) * 1e-3
        } else {
            1e-9
        };
        for t in times() {
            assert!(
                rel(&path.sample(t).g, &scene.collineation_at(t)) < tol.max(1e-9),
                "angle {angle} t {t}"
            );
        }
    }
    // Exactly π: without K refused with a reason, with K planned and flagged.
    let mut scene = Scene::random(&mut rng, Class::Rotation);
    scene.r0 = V3::new(0.0, 1.0, 0.0) * std::f64::consts::PI;
    let g0 = InitialCollineation::new(scene.collineation_at(0.0)).unwrap();
    let err = CollineationPath::plan(
        &g0,
        MotionRequest::Auto,
        None,
        &SelectionHints::default(),
        1e-6,
    )
    .unwrap_err();
    assert!(err.message().contains("π"), "{err}");
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let path = CollineationPath::plan(
        &g0,
        MotionRequest::Auto,
        Some(&k),
        &SelectionHints::default(),
        1e-6,
    )
    .unwrap();
    assert!(path
        .warnings()
        .contains(&servopath::geometry::Warning::HalfTurn));
    let mid = path.sample(0.5).g;
    let mut other = scene.clone();
    other.r0 = -scene.r0;
    let a = rel(&mid, &scene.collineation_at(0.5));
    let b = rel(&mid, &other.collineation_at(0.5));
    assert!(a.min(b) < 1e-9, "one of the two geodesics: {a:e} {b:e}");
    assert_eq!(path.sample(1.0).g, M3::identity());
}

#[test]
fn noisy_g0_still_starts_at_g0_and_ends_at_identity() {
    let mut rng = Rng::new(10);
    for class in [Class::Rotation, Class::Translation, Class::General] {
        for _ in 0..30 {
            let scene = Scene::random(&mut rng, class);
            let mut g0 = scene.collineation_at(0.0) * 3.0;
            for v in g0.iter_mut() {
                *v *= 1.0 + 1e-4 * rng.gauss();
            }
            let g = InitialCollineation::new(g0).unwrap();
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let request = match class {
                Class::Rotation => MotionRequest::Rotation,
                Class::Translation => MotionRequest::Translation,
                Class::General => MotionRequest::General,
            };
            let hints = SelectionHints {
                normal: Some(scene.normal),
                ..Default::default()
            };
            let path = CollineationPath::plan(&g, request, Some(&k), &hints, 1e-6).unwrap();
            assert!(rel(&path.sample(0.0).g, &(g0 / path.scale())) < 1e-13);
            assert_eq!(path.sample(1.0).g, M3::identity());
            assert!(path.fit_residual() > 0.0 && path.fit_residual() < 1e-2);
            // Close to the noise-free path in between.
            let e = rel(&path.sample(0.5).g, &scene.collineation_at(0.5));
            assert!(
                e < 1e-2,
                "{class:?}: mid-path off by {e:e}, residual {:e}",
                path.fit_residual()
            );
        }
    }
}

#[test]
fn the_paper_section_7_collineation_plans() {
    let g0 = M3::new(
        0.4603, 0.4145, -597.3284, -0.2476, 0.6107, -376.0835, -0.0001, 0.0006, -1.5281,
    );
    let k = Intrinsics::new(
        M3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0),
        "k",
    )
    .unwrap();
    let g = InitialCollineation::new(g0).unwrap();
    let path = CollineationPath::plan(
        &g,
        MotionRequest::Auto,
        Some(&k),
        &SelectionHints::default(),
        1e-6,
    )
    .unwrap();
    assert_eq!(path.motion(), Motion::General);
    assert_eq!(path.sample(1.0).g, M3::identity());
    assert!(rel(&path.sample(0.0).g, &(g0 / path.scale())) < 1e-13);
    for t in times() {
        assert!(path.sample(t).g.determinant() > 0.0);
    }
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let nan = M3::new(1.0, 0.0, f64::NAN, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    assert!(matches!(
        InitialCollineation::new(nan),
        Err(GeometryError::Invalid { .. })
    ));
    let singular = M3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0);
    assert!(matches!(
        InitialCollineation::new(singular),
        Err(GeometryError::Degenerate { .. })
    ));
    let nearly = M3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1e-14);
    assert!(InitialCollineation::new(nearly).is_err());
    let bad_k = M3::new(800.0, 0.0, 320.0, 0.1, 800.0, 240.0, 0.0, 0.0, 1.0);
    assert_eq!(Intrinsics::new(bad_k, "k").unwrap_err().field(), "k");
    let neg_f = M3::new(-800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
    assert!(Intrinsics::new(neg_f, "k").is_err());
    let last_row = M3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 2.0);
    assert!(Intrinsics::new(last_row, "k").is_err());
    // General without K, auto without K on a general G0.
    let mut rng = Rng::new(11);
    let scene = Scene::random(&mut rng, Class::General);
    let g0 = InitialCollineation::new(scene.collineation_at(0.0)).unwrap();
    let h = SelectionHints::default();
    assert!(matches!(
        CollineationPath::plan(&g0, MotionRequest::General, None, &h, 1e-6),
        Err(GeometryError::NeedsIntrinsics(_))
    ));
    assert!(matches!(
        CollineationPath::plan(&g0, MotionRequest::Auto, None, &h, 1e-6),
        Err(GeometryError::Undecidable(_))
    ));
    assert!(CollineationPath::plan(&g0, MotionRequest::Auto, None, &h, f64::NAN).is_err());
    assert!(servopath::geometry::Times::evenly(1).is_err());
    assert!(servopath::geometry::Times::from_list(vec![0.0, 1.5]).is_err());
    assert!(servopath::geometry::Times::from_list(vec![f64::NAN]).is_err());
}

/// Evenly spaced times are computed when read: k / (n − 1), both ends exact; a list is
/// read back as given.
#[test]
fn times_are_read_as_spaced_or_as_given() {
    use servopath::geometry::Times;
    let five: Vec<f64> = Times::evenly(5).unwrap().iter().collect();
    assert_eq!(five, [0.0, 0.25, 0.5, 0.75, 1.0]);
    let many = Times::evenly(101).unwrap();
    assert_eq!(many.len(), 101);
    assert_eq!(many.iter().len(), 101);
    for (k, t) in many.iter().enumerate() {
        assert_eq!(t, k as f64 / 100.0);
    }
    assert_eq!(many.iter().last(), Some(1.0));
    let list = vec![0.0, 0.3, 0.31, 1.0];
    let given = Times::from_list(list.clone()).unwrap();
    assert_eq!(given.iter().collect::<Vec<_>>(), list);
    assert_eq!(given.len(), 4);
}

/// docs/MATH.md, Section 5's first line: with eq. (1), x ∝ K H K⁻¹ x*; the printed
/// K⁺ H K does not map the desired image of a plane point to its initial image.
#[test]
fn printed_section5_collineation_maps_no_point_and_the_corrected_one_does() {
    let mut rng = Rng::new(55);
    for _ in 0..SCENES {
        let scene = Scene::visible(&mut rng, Class::General);
        let h = scene.r0_matrix() + scene.b0 / scene.distance * scene.normal.transpose();
        let xs = scene.points(&mut rng, 6, 0);
        let ok = paper::section5_collineation(&scene.k, &h, Printing::Corrected).unwrap();
        let bad = paper::section5_collineation(&scene.k, &h, Printing::AsPrinted).unwrap();
        let mut bad_error: f64 = 0.0;
        for x in &xs {
            let desired = scene.project(x, 1.0);
            let initial = scene.project(x, 0.0);
            let star = V3::new(desired[0], desired[1], 1.0);
            let pixel = |g: &M3| {
                let p = g * star;
                ((p.x / p.z - initial[0]).powi(2) + (p.y / p.z - initial[1]).powi(2)).sqrt()
            };
            assert!(pixel(&ok) < 1e-6, "corrected: {} px", pixel(&ok));
            bad_error = bad_error.max(pixel(&bad));
        }
        assert!(bad_error > 1.0, "printed: {bad_error} px");
    }
}

/// `motion: general` with K on a pure rotation (a wrist turn) or on no motion at all:
/// the decomposition of a rotation homography (equal singular values, up to rounding)
/// is the rotation itself with b0 = 0, unique, and it plans.
#[test]
fn general_with_k_plans_pure_rotations_and_no_motion() {
    let mut rng = Rng::new(59);
    for angle in [0.0, 1e-9, 1e-6, 1e-3, 0.5, 2.0, 3.0] {
        let mut scene = Scene::visible(&mut rng, Class::Rotation);
        scene.r0 = if angle == 0.0 {
            V3::zeros()
        } else {
            scene.r0.normalize() * angle
        };
        let g0 = InitialCollineation::new(scene.collineation_at(0.0) * 1.7).unwrap();
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let path = CollineationPath::plan(
            &g0,
            MotionRequest::General,
            Some(&k),
            &SelectionHints::default(),
            1e-6,
        )
        .unwrap_or_else(|e| panic!("angle {angle}: {e}"));
        let d = path.decomposition().expect("a decomposition");
        assert_eq!(d.candidates.len(), 1, "angle {angle}");
        assert!(!d.ambiguous);
        let c = d.chosen();
        assert!(
            c.translation.norm() < 1e-9,
            "angle {angle}: b0 = {}",
            c.translation
        );
        assert!(
            (c.rotation_vector - scene.r0).norm() < 1e-9,
            "angle {angle}"
        );
        for t in times() {
            let e = rel(&path.sample(t).g, &scene.collineation_at(t));
            assert!(e < 1e-9, "angle {angle}: G({t}) off by {e:e}");
        }
    }
}

/// Every motion request with K over a swept set of displacements: rotation angles from 0
/// to within 1e-6 of π, translations from 0 to 0.3 d*. Each answer is the true path to
/// within what its class leaves out (a rotation class ignores b0, a translation class
/// R0), or, with the "two geodesics" warning, one of the two geodesics of R0; a forced
/// class that cannot hold (a rotation asked of a 0.3 d* translation) may instead be
/// refused with a reason. `auto` and `general` always plan.
#[test]
fn swept_displacements_for_every_motion_request() {
    use servopath::geometry::Warning;
    use std::f64::consts::PI;
    let angles = [0.0, 1e-9, 1e-6, 1e-3, 0.5, 2.0, 3.0, PI - 1e-3, PI - 1e-6];
    let translations = [0.0, 1e-9, 1e-6, 1e-3, 0.3];
    let requests = [
        MotionRequest::Auto,
        MotionRequest::General,
        MotionRequest::Rotation,
        MotionRequest::Translation,
    ];
    let mut rng = Rng::new(61);
    let mut failures = Vec::new();
    for &angle in &angles {
        for &b in &translations {
            let mut scene = Scene::visible(&mut rng, Class::General);
            scene.r0 = scene.r0.normalize() * angle;
            scene.b0 = scene.b0.normalize() * b * scene.distance;
            // The other geodesic of the same R0, the long way round.
            let mut other = scene.clone();
            if angle > 0.0 {
                other.r0 = -scene.r0.normalize() * (2.0 * PI - angle);
            }
            let g0 = InitialCollineation::new(scene.collineation_at(0.0) * -2.3).unwrap();
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let hints = SelectionHints {
                normal: Some(scene.normal),
                ..Default::default()
            };
            for request in requests {
                let cell = format!("{request:?} angle {angle:e} b0 {b:e} d*");
                // A class forced on a displacement it leaves a large part of.
                let forced_misfit = match request {
                    MotionRequest::Rotation => b >= 0.3,
                    MotionRequest::Translation => angle >= 0.5,
                    _ => false,
                };
                let path = match CollineationPath::plan(&g0, request, Some(&k), &hints, 1e-6) {
                    Ok(p) => p,
                    Err(e) => {
                        if !forced_misfit || e.message().is_empty() {
                            failures.push(format!("{cell}: refused: {e}"));
                        }
                        continue;
                    }
                };
                if forced_misfit {
                    // Planned anyway: the answer must say how badly the class fits.
                    if path.fit_residual() < 1e-4 {
                        failures.push(format!(
                            "{cell}: planned with fit residual {:e}",
                            path.fit_residual()
                        ));
                    }
                    continue;
                }
                // What the planned class leaves out of the true displacement.
                let left_out = match path.motion() {
                    Motion::General => 0.0,
                    Motion::Rotation => b,
                    Motion::Translation => angle,
                    Motion::None => angle + b,
                };
                let tol = 10.0 * left_out + 1e-7;
                let two = path.warnings().contains(&Warning::HalfTurn);
                let worst = |s: &Scene| {
                    times()
                        .iter()
                        .map(|&t| rel(&path.sample(t).g, &s.collineation_at(t)))
                        .fold(0.0, f64::max)
                };
                let (truth, long_way) = (worst(&scene), worst(&other));
                let ok = truth <= tol || (two && long_way <= tol);
                if !ok {
                    failures.push(format!(
                        "{cell}: planned {:?}, off the truth by {truth:e} (the other geodesic \
                         {long_way:e}), tolerance {tol:e}, two-geodesics warning {two}",
                        path.motion()
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A virtual plane's three points are reconstructions: noise may put one of little
/// parallax behind the camera, so the true decomposition has 2 of the 3 in front while
/// the other rotation has all 3. With the data's epipole, that epipole decides among the
/// candidates with most points in front: the true pose in 20 of 20 scenes (before, only
/// the other rotation was left: bench/noise.py's 3 + 5 off the plane, 391 px off).
#[test]
fn the_epipole_decides_where_noise_put_a_plane_point_behind() {
    use servopath::geometry::path::decomposition::{decompose, Evidence};
    let mut rng = Rng::new(4);
    let mut checked = 0;
    while checked < 20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let n = scene.normal;
        let spread = n.x * n.x + n.y * n.y;
        if spread < 0.01 {
            continue;
        }
        let h = scene.r0_matrix() + scene.b0 * n.transpose() / scene.distance;
        // Two rays of the plane in front of the camera, and one that meets it behind.
        let c = (n.z + 0.5) / spread;
        let mut rays: Vec<V3> = scene
            .points(&mut rng, 2, 0)
            .iter()
            .map(|x| x / x.z)
            .collect();
        rays.push(V3::new(-c * n.x, -c * n.y, 1.0));
        assert!(rays[2].dot(&n) < 0.0 && rays[..2].iter().all(|r| r.dot(&n) > 0.0));
        let evidence = Evidence {
            rays: &rays,
            normal_hint: None,
            epipole_direction: Some(scene.b0),
            ..Default::default()
        };
        let Ok(d) = decompose(&h, &evidence) else {
            panic!("scene {checked}: not decomposed");
        };
        let chosen = d.chosen();
        assert!(
            (chosen.rotation - scene.r0_matrix()).norm() < 1e-8,
            "scene {checked}: {:?} chosen ({})",
            chosen.rotation_vector,
            d.reason.as_str()
        );
        checked += 1;
    }
}

/// Where the epipole fits both candidates' translations alike, it cannot choose; the
/// essential matrix of the F a virtual plane was built on can. The two candidates of
/// H = R + b nᵀ/d with the bisector of their translations as the epipole: the true pose
/// in 20 of 20 scenes once E is given, against 11 without (bench/noise.py's 3 + 6 off
/// the plane, seed 8, scene 95: the translations within 0.0002 of the epipole, 954 px off
/// with the rotation 2.9 rad from the pose of F).
#[test]
fn the_data_essential_matrix_decides_where_the_epipole_cannot() {
    use servopath::geometry::path::decomposition::{all_solutions, decompose, Evidence};
    use servopath::geometry::path::rotation::skew;
    let mut rng = Rng::new(5);
    let (mut checked, mut blind_right) = (0, 0);
    while checked < 20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let h = scene.r0_matrix() + scene.b0 * scene.normal.transpose() / scene.distance;
        let rays: Vec<V3> = scene
            .points(&mut rng, 3, 0)
            .iter()
            .map(|x| x / x.z)
            .collect();
        let truth =
            |c: &servopath::geometry::Candidate| (c.rotation - scene.r0_matrix()).norm() < 1e-8;
        let all = all_solutions(&h).unwrap();
        let in_front =
            |c: &&servopath::geometry::Candidate| rays.iter().all(|r| c.normal.dot(r) > 0.0);
        let valid: Vec<_> = all.iter().filter(in_front).collect();
        let [a, b] = valid[..] else { continue };
        let bisector = a.translation.normalize() + b.translation.normalize();
        let essential = skew(&scene.b0) * scene.r0_matrix();
        let evidence = |essential| Evidence {
            rays: &rays,
            epipole_direction: Some(bisector),
            essential,
            ..Default::default()
        };
        let d = decompose(&h, &evidence(Some(essential))).unwrap();
        assert!(truth(d.chosen()), "scene {checked}: {:?}", d.reason);
        let blind = decompose(&h, &evidence(None)).unwrap();
        blind_right += usize::from(truth(blind.chosen()));
        checked += 1;
    }
    assert!(
        blind_right < 20,
        "the test does not need E: {blind_right} of 20 without"
    );
}

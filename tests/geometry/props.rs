//! Property tests of the path for random valid and invalid inputs.

use crate::support::scene::{rel, Class, Rng, Scene, M3};
use proptest::prelude::*;
use servopath::geometry::{
    CollineationPath, InitialCollineation, Intrinsics, MotionRequest, SelectionHints,
};

fn class_of(i: u8) -> Class {
    match i % 3 {
        0 => Class::Rotation,
        1 => Class::Translation,
        _ => Class::General,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn valid_inputs_give_a_sound_path(seed in any::<u64>(), class in 0u8..3, lambda in -1e3f64..1e3, noise in 0f64..1e-5) {
        prop_assume!(lambda.abs() > 1e-6);
        let mut rng = Rng::new(seed);
        let scene = Scene::random(&mut rng, class_of(class));
        let mut g0 = scene.collineation_at(0.0) * lambda;
        for v in g0.iter_mut() { *v *= 1.0 + noise * rng.gauss(); }
        let g = InitialCollineation::new(g0).unwrap();
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let request = [MotionRequest::Rotation, MotionRequest::Translation, MotionRequest::General][class as usize % 3];
        let path = CollineationPath::plan(&g, request, Some(&k), &SelectionHints::default(), 1e-6).unwrap();
        prop_assert_eq!(path.sample(1.0).g, M3::identity());
        prop_assert!(rel(&path.sample(0.0).g, &(g0 / path.scale())) < 1e-12);
        let steps = 400;
        let samples: Vec<_> = (0..=steps).map(|i| path.sample(i as f64 / steps as f64)).collect();
        let max_rate = samples.iter().map(|s| s.g_dot.norm()).fold(0.0, f64::max);
        for w in samples.windows(2) {
            prop_assert!(w[1].g.determinant() > 0.0);
            prop_assert!(w[1].g.iter().chain(w[1].g_dot.iter()).all(|v| v.is_finite()));
            // Continuity (mean-value bound): ‖G(t + h) − G(t)‖ ≤ h max‖Ġ‖.
            let step = (w[1].g - w[0].g).norm();
            prop_assert!(step <= 1.01 * max_rate / steps as f64 + 1e-12 * w[0].g.norm(), "jump at t = {}", w[1].t);
        }
    }

    #[test]
    fn invalid_inputs_never_panic(entries in prop::array::uniform9(prop_oneof![
        Just(0.0), Just(1.0), Just(-1.0), Just(f64::NAN), Just(f64::INFINITY), Just(1e300), Just(1e-300), -1e3f64..1e3
    ]), motion in 0usize..4, with_k in any::<bool>(), tol in prop_oneof![Just(1e-6), Just(0.0), Just(f64::NAN), 1e-12f64..0.5]) {
        let g0 = M3::from_row_slice(&entries);
        let k = Intrinsics::new(M3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0), "k").unwrap();
        let request = [MotionRequest::Auto, MotionRequest::Rotation, MotionRequest::Translation, MotionRequest::General][motion];
        if let Ok(g) = InitialCollineation::new(g0) {
            if let Ok(path) = CollineationPath::plan(&g, request, with_k.then_some(&k), &SelectionHints::default(), tol) {
                for i in 0..=10 {
                    let s = path.sample(i as f64 / 10.0);
                    prop_assert!(s.g.iter().chain(s.g_dot.iter()).all(|v| v.is_finite()), "non-finite output for {g0}");
                }
            }
        }
    }
}

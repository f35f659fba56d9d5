//! The core of /validate: the dependence on K̂ is measured, not assumed.

use crate::support::scene::{Class, Rng, Scene};
use servopath::geometry::sensitivity::{default_references, validate, Comparison, Probe};
use servopath::geometry::{Deadline, Intrinsics, Motion, MotionRequest, Times};

#[test]
fn rotation_and_translation_are_exactly_invariant_general_is_not() {
    let mut rng = Rng::new(31);
    let times = Times::evenly(11).unwrap();
    for class in [Class::Rotation, Class::Translation, Class::General] {
        let scene = Scene::visible(&mut rng, class);
        let k = Intrinsics::new(scene.k, "k_hat").unwrap();
        let refs = default_references(&k).unwrap();
        assert_eq!(refs.len(), 4);
        let probe = Probe::Collineation(scene.collineation_at(0.0) * 2.0);
        let comparison = Comparison {
            motion: MotionRequest::Auto,
            tolerance: 1e-6,
            times: &times,
            tolerance_px: 1e-3,
            normal_hint: None,
            deadline: Deadline::NONE,
        };
        let report = validate(&probe, &k, &refs, &comparison).unwrap();
        assert_eq!(report.probe, servopath::geometry::sensitivity::Probed::Grid);
        match class {
            Class::General => {
                assert_eq!(report.motion, Motion::General);
                assert!(!report.invariant, "general motion depends on K̂: {report:?}");
                assert!(report.max_deviation_px > 0.01);
                assert!(report
                    .checks
                    .iter()
                    .any(|c| c.name == "rotation_part_independent_of_k" && !c.ok));
            }
            _ => {
                assert!(
                    report.invariant,
                    "{class:?} must be exactly invariant: {report:?}"
                );
                assert!(report.max_deviation_px < 1e-6);
            }
        }
    }
}

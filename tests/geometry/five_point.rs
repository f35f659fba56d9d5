//! The five-point essential matrix against the true relative pose.

use crate::support::scene::{matches, Class, Rng, Scene, V3};
use servopath::geometry::estimation::five_point::{calibrated_fundamental, essentials};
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

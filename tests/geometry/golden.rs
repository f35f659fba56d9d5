//! Golden vectors from public test suites: OpenCV's calib3d homography-decomposition
//! regression (`modules/calib3d/test/test_homography_decomp.cpp`, also in COLMAP's
//! `homography_matrix_test.cc`), its guard against improper rotations (OpenCV issue
//! 4978), and ViSP's homography tutorial. The numbers are quoted as published.
#![allow(clippy::excessive_precision)] // the reference numbers are quoted as published

use nalgebra::{Matrix3, Rotation3, Vector3};
use servopath::geometry::path::decomposition::all_solutions;
use servopath::geometry::{
    CollineationPath, InitialCollineation, Intrinsics, MotionRequest, SelectionHints,
};

type M3 = Matrix3<f64>;
type V3 = Vector3<f64>;

fn plan(h: M3, k: M3, hint: Option<V3>) -> CollineationPath {
    let g0 = InitialCollineation::new(h).unwrap();
    let k = Intrinsics::new(k, "k").unwrap();
    let hints = SelectionHints {
        normal: hint,
        ..Default::default()
    };
    CollineationPath::plan(&g0, MotionRequest::General, Some(&k), &hints, 1e-6).unwrap()
}

#[test]
fn opencv_regression_vector() {
    let k = M3::new(640.0, 0.0, 320.0, 0.0, 640.0, 240.0, 0.0, 0.0, 1.0);
    let h = M3::new(
        2.649157564634028,
        4.583875997496426,
        70.694447785121326,
        -1.072756858861583,
        3.533262150437228,
        1513.656999614321649,
        0.001303887589576,
        0.003042206876298,
        1.000000000000000,
    );
    let r = M3::new(
        0.43307983549125,
        0.545749113549648,
        -0.717356090899523,
        -0.85630229674426,
        0.497582023798831,
        -0.138414255706431,
        0.281404038139784,
        0.67421809131173,
        0.682818960388909,
    );
    let t = V3::new(1.826751712278038, 1.264718492450820, 0.195080809998819);
    let n = V3::new(0.244875830334816, 0.480857890778889, 0.841909446789566);
    let t2 = V3::new(1.099120790254, 0.884292090575, 1.727585654277);
    let n2 = V3::new(0.121284542853, 0.962723780988, 0.241770513474);
    for scale in [1.0, 3.0, -0.5] {
        let path = plan(h * scale, k, Some(n));
        assert!((path.scale().abs() - 2.535092389203 * scale.abs()).abs() < 1e-9 * scale.abs());
        let d = path.decomposition().unwrap();
        assert_eq!(d.candidates.len(), 2);
        let c = d.chosen();
        assert!(
            (c.rotation - r).amax() < 1e-9,
            "R off by {}",
            (c.rotation - r).amax()
        );
        assert!((c.translation - t).amax() < 1e-9);
        assert!((c.normal - n).amax() < 1e-9);
        let other = &d.candidates[1 - d.selected];
        assert!((other.translation - t2).amax() < 1e-9);
        assert!((other.normal - n2).amax() < 1e-9);
        assert_eq!(path.sample(1.0).g, M3::identity());
    }
}

#[test]
fn opencv_issue_4978_rotations_are_proper() {
    let h = M3::new(
        -0.102896, 0.270191, -0.0031153, 0.0406387, 1.19569, -0.0120456, 0.445351, 0.0410889, 1.0,
    );
    assert!(h.determinant() < 0.0);
    let mut s = h.singular_values();
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    let hn = h / (h.determinant().signum() * s[1]);
    let all = all_solutions(&hn).unwrap();
    assert_eq!(all.len(), 4);
    for c in &all {
        assert!((c.rotation.determinant() - 1.0).abs() < 1e-12);
        assert!((c.rotation + c.translation * c.normal.transpose() - hn).norm() < 1e-9);
    }
}

fn pose(t: V3, theta_u_deg: V3) -> (M3, V3) {
    (
        Rotation3::new(theta_u_deg * std::f64::consts::PI / 180.0).into_inner(),
        t,
    )
}

#[test]
fn visp_tutorial_vector() {
    let (b_r_o, b_t_o) = pose(V3::new(0.1, 0.0, 1.0), V3::new(0.0, 15.0, 0.0));
    let (a_r_b, a_t_b) = pose(V3::new(0.2, -0.1, 0.1), V3::new(-3.0, 20.0, 5.0));
    let n_b = b_r_o * V3::new(0.0, 0.0, 1.0);
    let d_b = n_b.dot(&b_t_o);
    let a_h_b = a_r_b + a_t_b * n_b.transpose() / d_b;
    // The reference points, seen in the desired frame b.
    let l = 0.1;
    let points: Vec<V3> = [(-l, -l), (2.0 * l, -l), (l, 3.0 * l), (-l, 4.0 * l)]
        .iter()
        .map(|&(x, y)| {
            let p = b_r_o * V3::new(x, y, 0.0) + b_t_o;
            p / p.z
        })
        .collect();
    let g0 = InitialCollineation::new(a_h_b * 0.7).unwrap();
    let k = Intrinsics::new(M3::identity(), "k").unwrap();
    let hints = SelectionHints {
        desired_points: &points,
        ..Default::default()
    };
    let path = CollineationPath::plan(&g0, MotionRequest::General, Some(&k), &hints, 1e-6).unwrap();
    let d = path.decomposition().unwrap();
    assert_eq!(d.candidates.len(), 2, "visibility leaves two");
    assert!(d.ambiguous);
    assert_eq!(d.reason.as_str(), "closest_to_optical_axis");
    let c = d.chosen();
    let deg = 180.0 / std::f64::consts::PI;
    assert!((c.translation - V3::new(0.2016519874, -0.1008259937, 0.1008259937)).amax() < 1e-9);
    assert!((c.rotation_vector * deg - V3::new(-3.0, 20.0, 5.0)).amax() < 1e-9);
    assert!((c.normal - V3::new(0.2588190451, 0.0, 0.9659258263)).amax() < 1e-9);
    let o = &d.candidates[1 - d.selected];
    assert!((o.rotation_vector * deg - V3::new(2.63, 25.46, 2.13)).amax() < 0.01);
    assert!((o.translation - V3::new(0.1509, 0.0075, 0.1953)).amax() < 1e-4);
    assert!((o.normal - V3::new(0.5693, -0.4538, 0.6855)).amax() < 1e-4);
}

#[test]
fn no_cliff_for_tiny_translations() {
    // OpenCV switches to "pure rotation" below ‖HᵀH − I‖∞ < 1e-3 and returns H as R.
    let k = M3::new(700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0);
    let r = Rotation3::new(V3::new(0.1, -0.2, 0.05)).into_inner();
    let n = V3::new(0.1, 0.2, 1.0).normalize();
    for size in [1e-2, 1e-4, 1e-6] {
        let b = V3::new(0.3, -0.2, 0.5) * size;
        let h = k * (r + b * n.transpose()) * k.try_inverse().unwrap();
        let path = plan(h, k, Some(n));
        let c = path.decomposition().unwrap().chosen().clone();
        assert!((c.rotation.transpose() * c.rotation - M3::identity()).norm() < 1e-12);
        assert!((c.rotation - r).norm() < 1e-6 * size.max(1e-3) * 1e3);
        assert_eq!(path.sample(1.0).g, M3::identity());
    }
}

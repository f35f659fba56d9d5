//! `robust: {}` on what a detector's matches hold beyond Gaussian noise: a target of two
//! faces whose noise is estimated, and mismatches that one displacement made alike.

use crate::noise::{in_view, input, noisy, two_faces};
use crate::support::scene::{Class, Rng, Scene};
use nalgebra::Vector2;
use servopath::geometry::estimation::RobustModel;
use servopath::geometry::features::{self, InlierThreshold, Plane};
use servopath::geometry::Intrinsics;

/// Two faces at 110°, about half the points on each and 10 % mismatched, with the noise
/// estimated: σ̂ is near the noise, not the second face's parallax. 20 scenes of 120
/// points at σ = 0.5 px: σ̂/σ within 0.7–1.4 in the median (1.09) and 0.5–4 in every
/// scene (0.86–3.2; the worst is a first plane that still reaches onto the second face);
/// both faces kept. Before the homography's σ was read off its own matches' median and
/// refitted while its mask shrank: 2.70 in the median, up to 8.6.
#[test]
fn two_faces_give_the_noise_not_their_parallax() {
    let mut rng = Rng::new(2061);
    let sigma = 0.5;
    let (mut ratios, mut kept, mut good) = (Vec::new(), 0usize, 0usize);
    while ratios.len() < 20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let faces = two_faces(&scene, &mut rng, 120, 70f64.to_radians());
        if !in_view(&scene, &faces) {
            continue;
        }
        let (mut initial, desired) = noisy(&scene, &faces, sigma, &mut rng);
        // Every twentieth pair of matches swapped in the initial image: 10 % mismatches.
        for j in (0..faces.len()).step_by(20) {
            initial.swap(j, j + 1);
        }
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut inp = input(&k, scene.normal, &initial, &desired, None);
        inp.robust = Some(InlierThreshold::FromNoise);
        let p = features::plan(&inp).unwrap();
        let noise = p.robust.and_then(|r| r.noise_px).expect("σ̂ reported");
        ratios.push(noise / sigma);
        let swapped = |j: usize| j % 20 < 2;
        good += (0..faces.len()).filter(|&j| !swapped(j)).count();
        kept += (0..faces.len())
            .filter(|&j| !swapped(j) && p.inliers[j])
            .count();
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    eprintln!(
        "two faces: σ̂/σ median {median:.3}, range {:.3}–{:.3}; good kept {kept} of {good}",
        ratios[0],
        ratios[ratios.len() - 1]
    );
    assert!((0.7..=1.4).contains(&median), "σ̂/σ median {median}");
    assert!(
        ratios[0] >= 0.5 && ratios[ratios.len() - 1] <= 4.0,
        "σ̂/σ {ratios:?}"
    );
    assert!(kept as f64 >= 0.95 * good as f64, "{kept} of {good}");
}

/// Mismatches of a repeated texture are displaced alike: 10 of a plane's 60 matches moved
/// 20–60 px along one image direction. One uncalibrated F holds them all with the plane
/// (its epipole at infinity along that direction), and they looked like parallax; the
/// calibrated F must also be the plane's pose, and drops them. With K, at σ = 0.3 px and
/// the noise estimated, 20 scenes: every mismatch flagged, the plane coplanar, its
/// homography the model.
#[test]
fn mismatches_displaced_alike_are_not_parallax() {
    let mut rng = Rng::new(2062);
    let mut scenes = 0;
    while scenes < 20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 60, 0);
        if !in_view(&scene, &xs) {
            continue;
        }
        scenes += 1;
        let (mut initial, desired) = noisy(&scene, &xs, 0.3, &mut rng);
        let angle = rng.range(0.0, std::f64::consts::PI);
        let along = Vector2::new(angle.cos(), angle.sin());
        for x in initial.iter_mut().skip(50) {
            *x += along * rng.range(20.0, 60.0);
        }
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut inp = input(&k, scene.normal, &initial, &desired, None);
        inp.robust = Some(InlierThreshold::FromNoise);
        let p = features::plan(&inp).unwrap();
        let robust = p.robust.expect("robust report");
        assert!(
            p.inliers[50..].iter().all(|&m| !m),
            "scene {scenes}: a mismatch kept: {:?} {robust:?}",
            &p.inliers[50..]
        );
        assert_eq!(robust.model, RobustModel::Homography, "scene {scenes}");
        assert_eq!(p.plane, Plane::Coplanar, "scene {scenes}");
    }
}

/// The caller's plane points are vouched for within one tail step of the band: a true
/// match of the second face whose detector error puts it 1–3 bands off F is kept and
/// defines the plane, where before it was a 422 ("is an outlier"); one 10 bands off stays
/// a 422. Two faces at 110° (120 points, σ = 0.2 px), a fixed 1 px threshold, the plane
/// points on the scene's plane with one of them moved across its epipolar line in the
/// initial image, 10 scenes.
#[test]
fn plane_points_just_outside_the_band_are_the_callers_word() {
    let mut rng = Rng::new(2063);
    let mut scenes = 0;
    while scenes < 10 {
        let scene = Scene::visible(&mut rng, Class::General);
        let faces = two_faces(&scene, &mut rng, 120, 70f64.to_radians());
        if !in_view(&scene, &faces) {
            continue;
        }
        scenes += 1;
        let (initial, desired) = noisy(&scene, &faces, 0.2, &mut rng);
        // Three of the scene's plane far apart: leftmost, rightmost, and the lowest.
        let on: Vec<usize> = (0..faces.len())
            .filter(|&j| (scene.normal.dot(&faces[j]) - scene.distance).abs() < 1e-9)
            .collect();
        let by = |key: &dyn Fn(usize) -> f64| {
            let best = on
                .iter()
                .copied()
                .max_by(|&a, &b| key(a).total_cmp(&key(b)));
            best.expect("points on the scene's plane")
        };
        let pp = [
            by(&|j| -desired[j].x),
            by(&|j| desired[j].x),
            by(&|j| desired[j].y),
        ];
        let moved = pp[0];
        let e0 = scene.epipole();
        let line = e0.cross(&nalgebra::Vector3::new(
            initial[moved].x,
            initial[moved].y,
            1.0,
        ));
        let across = Vector2::new(line.x, line.y).normalize();
        let k = Intrinsics::new(scene.k, "k").unwrap();
        for (shift, kept) in [(2.5, true), (14.0, false)] {
            let mut shifted = initial.clone();
            shifted[moved] += across * shift;
            let mut inp = input(&k, scene.normal, &shifted, &desired, Some(pp));
            inp.robust = Some(InlierThreshold::Pixels(1.0));
            match features::plan(&inp) {
                Ok(p) if kept => {
                    assert!(p.inliers[moved], "scene {scenes}: the plane point dropped");
                    assert_eq!(p.plane, Plane::Virtual(pp), "scene {scenes}");
                }
                Err(e) if !kept => {
                    assert!(e.to_string().contains("outlier"), "scene {scenes}: {e}")
                }
                other => panic!("scene {scenes}, moved {shift} px: {other:?}"),
            }
        }
    }
}

/// The minimal samples' homography (4 matches, an 8 × 8 solve) is the DLT's: on exact
/// matches of 20 scenes' planes within 1e-7 of each other (unit norm, sign fixed; 2e-9
/// seen), and none where three of the points are collinear.
/// The 8-point samples' F by elimination is the 8-point F of the eigenproblem: within
/// 1e-7 (unit norm, up to sign) on 20 exact scenes of 8 points in general position, and
/// `None` where the 8 are coplanar (a three-dimensional null space: F = [e]× H for any e).
#[test]
fn the_minimal_fundamental_is_the_8_points() {
    use servopath::geometry::estimation::epipolar::{fundamental_linear, fundamental_minimal};
    let mut rng = Rng::new(2065);
    for scene_no in 0..20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 2, 6);
        let (initial, desired) = noisy(&scene, &xs, 0.0, &mut rng);
        let minimal =
            fundamental_minimal(&desired, &initial).expect("eight points in general position");
        let (linear, _) = fundamental_linear(&desired, &initial).unwrap();
        let gap = (minimal - linear).norm().min((minimal + linear).norm());
        assert!(gap < 1e-7, "scene {scene_no}: {gap:e}");
        let xs = scene.points(&mut rng, 8, 0);
        let (initial, desired) = noisy(&scene, &xs, 0.0, &mut rng);
        assert!(
            fundamental_minimal(&desired, &initial).is_none(),
            "scene {scene_no}: coplanar"
        );
    }
}

#[test]
fn the_minimal_homography_is_the_dlts() {
    use servopath::geometry::estimation::homography::{homography_dlt, homography_minimal};
    let mut rng = Rng::new(2064);
    let unit = |g: nalgebra::Matrix3<f64>| {
        let g = g / g.norm();
        if g[(2, 2)] < 0.0 {
            -g
        } else {
            g
        }
    };
    for scene_no in 0..20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 4, 0);
        let (initial, desired) = noisy(&scene, &xs, 0.0, &mut rng);
        let minimal =
            homography_minimal(&desired, &initial).expect("four points in general position");
        let dlt = homography_dlt(&desired, &initial).unwrap();
        let gap = (unit(minimal) - unit(dlt)).norm();
        assert!(gap < 1e-7, "scene {scene_no}: {gap:e}");
        // The fourth desired point moved onto the line of the first two.
        let mut collinear = desired.clone();
        collinear[3] = desired[0] + (desired[1] - desired[0]) * 0.37;
        assert!(
            homography_minimal(&collinear, &initial).is_none(),
            "scene {scene_no}"
        );
    }
}

/// A plane with scattered mismatches, enough of them (≥ 8) that the robust loop tries
/// them as parallax: with K it fits a calibrated F to do so, and where it then takes the
/// plane's mask it hands that F on, so that the plane test refines it instead of drawing
/// fives again. 20 scenes of 80 points, 12 of them mismatched, σ = 0.5 px, the noise
/// estimated: the model is the homography, the F handed on (it was not before), and
/// refined on the plane's inliers its Sampson cost at most 5 % above the fives' (3 scenes
/// 0.8–4.4 % above, 6 below by 3–46 %: on a plane the fives' best is not always the
/// least); the plan coplanar in all 20.
#[test]
fn the_plane_test_starts_from_the_pose_the_robust_loop_tried() {
    use servopath::geometry::estimation::five_point::{calibrated_fundamental, refine_calibrated};
    use servopath::geometry::estimation::robust::robust_inliers;
    use servopath::geometry::estimation::sampson_distance;
    use servopath::geometry::linalg::Mat3;
    use servopath::geometry::Deadline;
    let mut rng = Rng::new(2063);
    let (mut scenes, mut worst) = (0, 0.0f64);
    while scenes < 20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 80, 0);
        if !in_view(&scene, &xs) {
            continue;
        }
        scenes += 1;
        let (mut initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        for x in initial.iter_mut().skip(68) {
            *x += Vector2::new(rng.range(-80.0, 80.0), rng.range(-80.0, 80.0));
        }
        let (k, k_inv) = (scene.k, scene.k_inv());
        let fit = robust_inliers(
            &desired,
            &initial,
            InlierThreshold::FromNoise,
            None,
            None,
            Some((&k, &k_inv)),
            Deadline::NONE,
        )
        .unwrap();
        assert_eq!(fit.report.model, RobustModel::Homography, "scene {scenes}");
        let tried = fit.calibrated.expect("the calibrated F handed on");
        let on: Vec<usize> = (0..80).filter(|&j| fit.mask[j]).collect();
        let d: Vec<_> = on.iter().map(|&j| desired[j]).collect();
        let i: Vec<_> = on.iter().map(|&j| initial[j]).collect();
        let cost = |f: &Mat3| -> f64 {
            d.iter()
                .zip(&i)
                .map(|(d, i)| sampson_distance(f, d, i).powi(2))
                .sum()
        };
        let refined = refine_calibrated(&tried, &d, &i, &k, &k_inv).unwrap();
        let (fives, _) = calibrated_fundamental(&d, &i, &k, &k_inv, None).unwrap();
        let above = cost(&refined) / cost(&fives) - 1.0;
        worst = worst.max(above);
        assert!(
            above <= 0.05,
            "scene {scenes}: {:.1} % above",
            100.0 * above
        );
        let kk = Intrinsics::new(scene.k, "k").unwrap();
        let mut inp = input(&kk, scene.normal, &initial, &desired, None);
        inp.robust = Some(InlierThreshold::FromNoise);
        let p = features::plan(&inp).unwrap();
        assert_eq!(p.plane, Plane::Coplanar, "scene {scenes}");
    }
    eprintln!(
        "refined from the robust loop's F: at most {:.2} % above the fives",
        100.0 * worst
    );
}

//! Noisy matches: plane-or-not decided by the data at the noise levels of real trackers,
//! and a virtual plane asked for on points that cannot give one.

use crate::support::scene::{Class, Rng, Scene, V3};
use nalgebra::Vector2;
use servopath::geometry::estimation::coplanarity::PlaneTest;
use servopath::geometry::features::{self, FeatureInput, Plane};
use servopath::geometry::{Intrinsics, MotionRequest, Times, Undetermined, Warning};

/// The projections of `xs` in both images, with Gaussian noise of `sigma` px.
pub(crate) fn noisy(
    scene: &Scene,
    xs: &[V3],
    sigma: f64,
    rng: &mut Rng,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let mut image = |t: f64| -> Vec<Vector2<f64>> {
        xs.iter()
            .map(|x| {
                let [u, v] = scene.project(x, t);
                Vector2::new(u + sigma * rng.gauss(), v + sigma * rng.gauss())
            })
            .collect()
    };
    let initial = image(0.0);
    let desired = image(1.0);
    (initial, desired)
}

/// The request of the tests: K and the plane's normal known, everything else by default.
pub(crate) fn input<'a>(
    k: &'a Intrinsics,
    normal: V3,
    initial: &'a [Vector2<f64>],
    desired: &'a [Vector2<f64>],
    plane_points: Option<[usize; 3]>,
) -> FeatureInput<'a> {
    FeatureInput {
        k: Some(k),
        normal_hint: Some(normal),
        plane_points,
        ..FeatureInput::of_matches(initial, desired)
    }
}

fn plan(
    scene: &Scene,
    initial: &[Vector2<f64>],
    desired: &[Vector2<f64>],
    plane_points: Option<[usize; 3]>,
) -> Result<features::FeaturePlan, servopath::geometry::GeometryError> {
    let k = Intrinsics::new(scene.k, "k").unwrap();
    features::plan(&input(&k, scene.normal, initial, desired, plane_points))
}

/// Points off the plane by 10–30 % of their depth on it, either side.
pub(crate) fn off_plane(scene: &Scene, rng: &mut Rng, on: usize, off: usize) -> Vec<V3> {
    let mut xs = scene.points(rng, on + off, 0);
    for x in xs.iter_mut().skip(on) {
        let sign = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
        *x *= 1.0 + sign * rng.range(0.1, 0.3);
    }
    xs
}

#[test]
fn noisy_coplanar_targets_are_found_coplanar() {
    for sigma in [0.25, 0.5, 1.0] {
        let mut rng = Rng::new(2001);
        let mut coplanar = 0;
        for _ in 0..100 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = scene.points(&mut rng, 20, 0);
            let (initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
            let p = plan(&scene, &initial, &desired, None).unwrap();
            let e = p.plane_evidence.expect("20 points: the data decide");
            assert!(
                (e.noise_px / sigma) > 0.3 && (e.noise_px / sigma) < 3.0,
                "σ̂ {} for σ {sigma}",
                e.noise_px
            );
            coplanar += usize::from(p.plane == Plane::Coplanar && e.coplanar);
        }
        assert!(coplanar >= 99, "σ = {sigma}: {coplanar} of 100 coplanar");
    }
}

#[test]
fn noisy_targets_off_their_plane_are_found_non_coplanar() {
    for sigma in [0.25, 0.5, 1.0] {
        let mut rng = Rng::new(2002);
        let mut found = 0;
        for _ in 0..100 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = off_plane(&scene, &mut rng, 4, 12);
            let (initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
            match plan(&scene, &initial, &desired, None) {
                Ok(p) => {
                    let ok = p.plane_evidence.is_some_and(|e| !e.coplanar)
                        && matches!(p.plane, Plane::Virtual(_));
                    if !ok {
                        eprintln!("σ {sigma}: {:?} {:?}", p.plane, p.plane_evidence);
                    }
                    found += usize::from(ok);
                }
                Err(e) => eprintln!("σ {sigma}: {e}"),
            }
        }
        assert!(found >= 95, "σ = {sigma}: {found} of 100 non-coplanar");
    }
}

#[test]
fn a_virtual_plane_asked_of_coplanar_points_gets_the_homography_and_a_warning() {
    let mut rng = Rng::new(2003);
    for _ in 0..20 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 16, 0);
        let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        let p = plan(&scene, &initial, &desired, Some([0, 1, 2])).unwrap();
        assert_eq!(p.plane, Plane::Coplanar);
        assert!(p.epipole.is_none() || p.epipole_source != Some(features::Source::Estimated));
        assert!(p
            .warnings
            .contains(&Warning::EpipoleUndetermined(Undetermined::NoParallax)));
        assert!(p.beta.iter().all(|&b| b == 0.0));
    }
}

/// A plane and one point off it leave a family of fundamental matrices: the test finds
/// the parallax, and without K the plan says that F is not determined instead of taking
/// an epipole from it; the point off the plane is the one with the largest residual.
/// With K they determine E: the point gets its β and follows its true path.
#[test]
fn one_point_off_the_plane_does_not_determine_f() {
    let mut rng = Rng::new(2005);
    let mut planned = 0;
    for _ in 0..1000 {
        if planned == 20 {
            break;
        }
        let scene = Scene::visible(&mut rng, Class::General);
        let mut xs = scene.points(&mut rng, 16, 0);
        xs[15] *= 1.25;
        let truth_parallax = {
            let [u, v] = scene.project(&xs[15], 0.0);
            let [a, b] = scene.project(&(xs[15] / 1.25), 0.0);
            (u - a).hypot(v - b)
        };
        if truth_parallax < 10.0 || !in_view(&scene, &xs) {
            continue;
        }
        planned += 1;
        let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        let calibrated = plan(&scene, &initial, &desired, None).unwrap();
        assert!(matches!(calibrated.plane, Plane::Virtual(_)));
        let [u, v] = scene.project(&xs[15], 0.5);
        let s = calibrated
            .trajectories(&Times::evenly(3).unwrap(), None, None)
            .unwrap();
        let off = s.sample_points(1)[15];
        assert!(
            (off[0] - u).hypot(off[1] - v) < 0.25 * truth_parallax,
            "with K the point off the plane follows its path: {off:?} against {u}, {v}"
        );
        // Without K (and so a path that needs none: the motion taken as a translation).
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut uncalibrated = input(&k, scene.normal, &initial, &desired, None);
        uncalibrated.k = None;
        uncalibrated.motion = MotionRequest::Translation;
        let p = features::plan(&uncalibrated).unwrap();
        assert_eq!(p.plane, Plane::Coplanar, "{:?}", p.plane_evidence);
        assert!(
            p.warnings
                .contains(&Warning::EpipoleUndetermined(Undetermined::FewOffPlane {
                    off_plane: 1
                })),
            "{:?}",
            p.warnings
        );
        assert!(p.beta.iter().all(|&b| b == 0.0));
        let worst = (0..16)
            .max_by(|&a, &b| p.residual_px[a].total_cmp(&p.residual_px[b]))
            .unwrap();
        assert_eq!(worst, 15);
    }
    assert!(
        planned >= 10,
        "only {planned} scenes with 10 px of parallax"
    );
}

/// The share of point-samples whose truth lies inside the predicted 95 % ellipse, over
/// `draws` noisy draws (σ = 0.5 px) of a planar target of `points` points, σ propagated
/// as the plan's `plane_evidence` has it (estimated, or the caller's `noise_px`); and
/// whether every draw was planned coplanar.
fn coverage(seed: u64, points: usize, draws: usize, noise_px: Option<f64>) -> (f64, bool) {
    use servopath::geometry::features::uncertainty::propagate;
    use servopath::geometry::{Deadline, Times};
    let mut rng = Rng::new(seed);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, points, 0);
    let times = Times::from_list(vec![0.25, 0.5, 0.75]).unwrap();
    let sigma = 0.5;
    let (mut inside, mut total, mut coplanar) = (0usize, 0usize, true);
    for _ in 0..draws {
        let (initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut input = input(&k, scene.normal, &initial, &desired, None);
        input.noise_px = noise_px;
        let p = features::plan(&input).unwrap();
        coplanar &= p.plane == Plane::Coplanar;
        let noise = p.plane_evidence.unwrap().noise_px;
        let u = propagate(&input, &p, &times, noise, Deadline::NONE).unwrap();
        let tr = p.trajectories(&times, None, None).unwrap();
        for (s, t) in times.iter().enumerate() {
            for (j, x) in xs.iter().enumerate() {
                let truth = scene.project(x, t);
                let got = tr.sample_points(s)[j];
                let (dx, dy) = (got[0] - truth[0], got[1] - truth[1]);
                let [a, b, c] = u.covariances[s * xs.len() + j];
                let det = a * c - b * b;
                // dᵀ C⁻¹ d against the 95 % quantile of χ² with 2 degrees of freedom.
                let m2 = (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
                inside += usize::from(m2 <= 5.991);
                total += 1;
            }
        }
    }
    let share = inside as f64 / total as f64;
    eprintln!(
        "{points} points: {inside} of {total} point-samples inside the 95 % ellipses ({:.1} %)",
        100.0 * share
    );
    (share, coplanar)
}

#[test]
fn the_predicted_covariance_covers_the_truth_95_times_in_100() {
    let (coverage, _) = coverage(2004, 40, 200, None);
    assert!((0.93..=0.97).contains(&coverage), "coverage {coverage}");
}

/// Every point inside the initial image, as a tracker sees them.
pub(crate) fn in_view(scene: &Scene, xs: &[V3]) -> bool {
    xs.iter().all(|x| {
        let [u, v] = scene.project(x, 0.0);
        (0.0..scene.width).contains(&u) && (0.0..scene.height).contains(&v)
    })
}

/// The last four matches made gross mismatches: moved 30–80 px across the true
/// epipolar line of their initial position.
pub(crate) fn mismatch_last_four(
    scene: &Scene,
    xs: &[V3],
    initial: &mut [Vector2<f64>],
    rng: &mut Rng,
) {
    let (n, e0) = (xs.len(), scene.epipole());
    for j in n - 4..n {
        let [u, v] = scene.project(&xs[j], 0.0);
        let along = Vector2::new(u - e0.x / e0.z, v - e0.y / e0.z).normalize();
        let across = Vector2::new(-along.y, along.x);
        let sign = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
        initial[j] += across * sign * rng.range(30.0, 80.0);
    }
}

/// Outliers among noisy matches of a plane with no threshold given: the threshold comes
/// from the noise the matches show, so it follows σ where a fixed one cannot. Targets of
/// 20 points with 4 gross mismatches each, moved 30–80 px across their true epipolar
/// line in the initial image; σ = 0.5 and 2 px, 30 scenes each. Every mismatch is
/// flagged, ≥ 95 % of the good matches are kept, σ̂ is within 15 % of σ in the median
/// and within a factor 2 in every scene. (A fixed 2 px on the transfer error keeps far
/// fewer at σ = 2: printed.)
#[test]
fn outliers_are_found_with_a_threshold_from_the_noise() {
    use servopath::geometry::features::InlierThreshold;
    let mut rng = Rng::new(2006);
    for sigma in [0.5, 2.0] {
        let (mut kept, mut good, mut kept_fixed) = (0usize, 0usize, 0usize);
        let mut ratios = Vec::new();
        while ratios.len() < 30 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = scene.points(&mut rng, 20, 0);
            let inside = in_view(&scene, &xs);
            if !inside {
                continue;
            }
            let (mut initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
            let n = xs.len();
            mismatch_last_four(&scene, &xs, &mut initial, &mut rng);
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let mut inp = input(&k, scene.normal, &initial, &desired, None);
            inp.robust = Some(InlierThreshold::FromNoise);
            let p = features::plan(&inp).unwrap_or_else(|e| panic!("σ {sigma}: {e}"));
            assert!(
                p.inliers[n - 4..].iter().all(|&m| !m),
                "σ {sigma}: a mismatch kept: {:?} {:?}",
                p.inliers,
                p.robust
            );
            good += n - 4;
            kept += p.inliers[..n - 4].iter().filter(|&&m| m).count();
            let noise = p.robust.and_then(|r| r.noise_px).expect("σ̂ reported");
            ratios.push(noise / sigma);
            inp.robust = Some(InlierThreshold::Pixels(2.0));
            if let Ok(p) = features::plan(&inp) {
                kept_fixed += p.inliers[..n - 4].iter().filter(|&&m| m).count();
            }
        }
        ratios.sort_by(f64::total_cmp);
        let median = ratios[ratios.len() / 2];
        eprintln!(
            "σ {sigma}: good matches kept {kept} of {good} (a fixed 2 px: {kept_fixed}); \
             σ̂/σ median {median:.3}, range {:.3}–{:.3}",
            ratios[0],
            ratios[ratios.len() - 1]
        );
        assert!(
            kept as f64 >= 0.95 * good as f64,
            "σ {sigma}: kept {kept} of {good}"
        );
        assert!(
            (median - 1.0).abs() <= 0.15,
            "σ {sigma}: σ̂/σ median {median}"
        );
        assert!(
            ratios[0] >= 0.5 && ratios[ratios.len() - 1] <= 2.0,
            "σ {sigma}: σ̂/σ {ratios:?}"
        );
    }
}

/// Too few matches to estimate the noise: a 422 that says to give a threshold.
#[test]
fn a_threshold_from_the_noise_needs_eight_matches() {
    use servopath::geometry::features::InlierThreshold;
    let mut rng = Rng::new(2007);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 6, 0);
    let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let mut inp = input(&k, scene.normal, &initial, &desired, None);
    inp.robust = Some(InlierThreshold::FromNoise);
    let err = features::plan(&inp).unwrap_err();
    assert_eq!(err.field(), "robust.threshold_px");
    assert!(err.message().contains("threshold_px"), "{err}");
}

/// The same off the plane, where σ̂ from the homography is raised by the parallax and
/// only F's σ (which runs low on a plane) bounds it: 4 points on the plane and 12 off by
/// 10–30 % of their depth, 4 of them mismatched as above, σ = 0.5 and 2 px, 30 scenes
/// each, against a fixed 2 px. What holds (docs/MATH.md, "Outliers"): at σ = 0.5 at most
/// 10 of the 120 mismatches kept and 85 % of the good matches; at σ = 2 at most a third of
/// the mismatches kept (44 before K narrowed F's masks) and no fewer good matches than
/// with the fixed 2 px.
#[test]
fn outliers_off_the_plane_with_a_threshold_from_the_noise() {
    use servopath::geometry::features::InlierThreshold;
    let mut rng = Rng::new(2008);
    for sigma in [0.5, 2.0] {
        let mut scenes = 0;
        let (mut missed, mut kept, mut good) = (0usize, 0usize, 0usize);
        let (mut missed_fixed, mut kept_fixed) = (0usize, 0usize);
        while scenes < 30 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = off_plane(&scene, &mut rng, 4, 12);
            let inside = in_view(&scene, &xs);
            if !inside {
                continue;
            }
            scenes += 1;
            let (mut initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
            let n = xs.len();
            mismatch_last_four(&scene, &xs, &mut initial, &mut rng);
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let mut inp = input(&k, scene.normal, &initial, &desired, None);
            for (threshold, missed, kept) in [
                (InlierThreshold::FromNoise, &mut missed, &mut kept),
                (
                    InlierThreshold::Pixels(2.0),
                    &mut missed_fixed,
                    &mut kept_fixed,
                ),
            ] {
                inp.robust = Some(threshold);
                if let Ok(p) = features::plan(&inp) {
                    *missed += p.inliers[n - 4..].iter().filter(|&&m| m).count();
                    *kept += p.inliers[..n - 4].iter().filter(|&&m| m).count();
                }
            }
            good += n - 4;
        }
        eprintln!(
            "σ {sigma}: mismatches kept {missed} of {}, good kept {kept} of {good}; \
             a fixed 2 px: {missed_fixed} and {kept_fixed}",
            4 * scenes
        );
        if sigma < 1.0 {
            assert!(missed <= 10, "σ {sigma}: {missed} mismatches kept");
            assert!(
                kept as f64 >= 0.85 * good as f64,
                "σ {sigma}: {kept} of {good}"
            );
        } else {
            assert!(missed <= 40, "σ {sigma}: {missed} mismatches kept");
            assert!(kept >= kept_fixed, "σ {sigma}: {kept} < {kept_fixed}");
        }
    }
}

/// A pure rotation asked for a virtual plane (`plane_points`) has no parallax: at every
/// n from 4 on, exact data, the homography of all points is planned with the warning,
/// exactly, where a virtual plane needed F and was a 422.
#[test]
fn a_pure_rotation_with_plane_points_is_planned_at_every_n() {
    let mut rng = Rng::new(2011);
    for n in 4..=12 {
        for _ in 0..5 {
            let scene = Scene::visible(&mut rng, Class::Rotation);
            let xs = off_plane(&scene, &mut rng, n.min(3), n - n.min(3));
            let (initial, desired) = noisy(&scene, &xs, 0.0, &mut rng);
            let p = plan(&scene, &initial, &desired, Some([0, 1, 2]))
                .unwrap_or_else(|e| panic!("n = {n}: {e}"));
            assert_eq!(p.plane, Plane::Coplanar, "n = {n}");
            assert!(p
                .warnings
                .contains(&Warning::EpipoleUndetermined(Undetermined::NoParallax)));
            let times = servopath::geometry::Times::evenly(11).unwrap();
            let tr = p.trajectories(&times, None, None).unwrap();
            for (k, t) in times.iter().enumerate() {
                for (i, x) in xs.iter().enumerate() {
                    let [u, v] = scene.project(x, t);
                    let s = tr.sample_points(k)[i];
                    assert!((s[0] - u).hypot(s[1] - v) < 1e-6, "n = {n}, t = {t}");
                }
            }
        }
    }
}

/// With `g0` given, a plane and one point off it leave F undetermined too (without K):
/// the given homography is planned with the warning, not refused.
#[test]
fn a_given_g0_with_one_point_off_the_plane_is_planned_with_a_warning() {
    let mut rng = Rng::new(2013);
    let mut planned = 0;
    for _ in 0..200 {
        if planned == 10 {
            break;
        }
        let scene = Scene::visible(&mut rng, Class::General);
        let mut xs = scene.points(&mut rng, 16, 0);
        xs[15] *= 1.25;
        if !in_view(&scene, &xs) {
            continue;
        }
        planned += 1;
        let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let mut given = input(&k, scene.normal, &initial, &desired, None);
        given.g0 = Some(scene.collineation_at(0.0));
        given.k = None;
        given.motion = MotionRequest::Translation;
        let p = features::plan(&given).unwrap();
        assert_eq!(p.plane, Plane::Given);
        assert!(
            p.warnings
                .iter()
                .any(|w| matches!(w, Warning::EpipoleUndetermined(_))),
            "{:?}",
            p.warnings
        );
    }
    assert!(planned >= 5, "only {planned} scenes in view");
}

/// A planar target of 5–9 points, the plate of dots a cell tracks, at σ = 0.5 and 1 px:
/// coplanar in at least 99 of 100 draws with the default noise level, and with the
/// tracker's own `noise_px`; `plane_evidence` says which test decided, at every n.
#[test]
fn few_point_planar_targets_are_found_coplanar() {
    for n in 5..=9 {
        for sigma in [0.5, 1.0] {
            for given in [None, Some(sigma)] {
                let mut rng = Rng::new(2017 + n as u64);
                let mut coplanar = 0;
                for _ in 0..100 {
                    let scene = Scene::visible(&mut rng, Class::General);
                    let xs = scene.points(&mut rng, n, 0);
                    let (initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
                    let k = Intrinsics::new(scene.k, "k").unwrap();
                    let mut inp = input(&k, scene.normal, &initial, &desired, None);
                    inp.noise_px = given;
                    let p = features::plan(&inp).unwrap_or_else(|e| panic!("n = {n}: {e}"));
                    let e = p.plane_evidence.expect("the test decided");
                    let want = if given.is_some() {
                        PlaneTest::ChiSquareGiven
                    } else {
                        PlaneTest::ChiSquareDefault
                    };
                    assert_eq!(e.test, want);
                    coplanar += usize::from(p.plane == Plane::Coplanar && e.coplanar);
                }
                assert!(
                    coplanar >= 99,
                    "n = {n}, σ = {sigma}, noise_px {given:?}: {coplanar} of 100 coplanar"
                );
            }
        }
    }
}

/// 8 and 9 points, 4 of them off the plane by 10–30 % of their depth, at the tracker's
/// σ: not coplanar, planned with a virtual plane, in at least 95 of 100 draws.
#[test]
fn few_point_targets_off_their_plane_are_found_non_coplanar() {
    for n in [8, 9] {
        let sigma = 0.5;
        let mut rng = Rng::new(2031 + n as u64);
        let mut found = 0;
        for _ in 0..100 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = off_plane(&scene, &mut rng, n - 4, 4);
            let (initial, desired) = noisy(&scene, &xs, sigma, &mut rng);
            let k = Intrinsics::new(scene.k, "k").unwrap();
            let mut inp = input(&k, scene.normal, &initial, &desired, None);
            inp.noise_px = Some(sigma);
            if let Ok(p) = features::plan(&inp) {
                found += usize::from(
                    p.plane_evidence.is_some_and(|e| !e.coplanar)
                        && matches!(p.plane, Plane::Virtual(_)),
                );
            }
        }
        assert!(found >= 95, "n = {n}: {found} of 100 non-coplanar");
    }
}

/// The uncertainty of a 5-, 7-, 8- and 9-point planar target at the tracker's σ
/// (`noise_px`): the 95 % ellipses hold the truth 93–97 times in 100 at every n.
#[test]
fn the_predicted_covariance_of_five_to_nine_points_covers_the_truth() {
    for (points, seed) in [(5, 2051), (7, 2052), (8, 2053), (9, 2054)] {
        let (coverage, coplanar) = coverage(seed, points, 300, Some(0.5));
        assert!(coplanar, "n = {points}");
        assert!(
            (0.93..=0.97).contains(&coverage),
            "n = {points}: coverage {coverage}"
        );
    }
}

/// The uncertainty of a 6-point planar target at the tracker's σ (`noise_px`): the 95 %
/// ellipses hold the truth 93–97 times in 100.
#[test]
fn the_predicted_covariance_of_six_points_covers_the_truth() {
    let (coverage, coplanar) = coverage(2041, 6, 400, Some(0.5));
    assert!(coplanar);
    assert!((0.93..=0.97).contains(&coverage), "coverage {coverage}");
}

/// A 7-point planar target at σ = 0.5 px whose noise leaves no decomposition with every
/// point in front (a small translation: the normal is barely in the data): planned, with
/// the warning that says so, near the truth — not refused. The draws of the coverage test
/// at n = 7 (seed 2052) hold such a case.
#[test]
fn a_plane_whose_noise_puts_a_point_behind_every_decomposition_is_planned() {
    let mut rng = Rng::new(2052);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 7, 0);
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let mut found = 0;
    for _ in 0..300 {
        let (initial, desired) = noisy(&scene, &xs, 0.5, &mut rng);
        let mut inp = input(&k, scene.normal, &initial, &desired, None);
        inp.noise_px = Some(0.5);
        let p = features::plan(&inp).unwrap();
        let behind = p
            .path
            .warnings()
            .iter()
            .any(|w| matches!(w, Warning::PointsBehindPlane { .. }));
        if !behind {
            continue;
        }
        found += 1;
        let times = servopath::geometry::Times::from_list(vec![0.5]).unwrap();
        let tr = p.trajectories(&times, None, None).unwrap();
        for (j, x) in xs.iter().enumerate() {
            let [u, v] = scene.project(x, 0.5);
            let got = tr.sample_points(0)[j];
            assert!((got[0] - u).hypot(got[1] - v) < 5.0, "point {j}: {got:?}");
        }
    }
    assert!(found >= 1, "no such draw");
}

/// With K the plane test is against E (5 degrees of freedom, n − 5 for the noise): 3
/// points on a plane and 9 off it by 10–30 % of their depth, σ = 1 px, are found off
/// the plane more often than by F's test (n − 8 for the noise), and planar 12-point
/// targets stay coplanar.
#[test]
fn with_k_the_plane_test_is_against_the_essential_matrix() {
    use servopath::geometry::estimation::coplanarity::plane_evidence;
    use servopath::geometry::estimation::estimate_homography;
    let mut rng = Rng::new(2029);
    let (mut calibrated, mut uncalibrated, mut planar) = (0, 0, 0);
    for _ in 0..100 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = off_plane(&scene, &mut rng, 3, 9);
        let (initial, desired) = noisy(&scene, &xs, 1.0, &mut rng);
        let p = plan(&scene, &initial, &desired, Some([0, 1, 2])).unwrap();
        let e = p.plane_evidence.unwrap();
        assert_eq!(e.test, PlaneTest::FisherCalibrated);
        calibrated += usize::from(!e.coplanar);
        let h = estimate_homography(&desired, &initial).unwrap();
        let f_test = plane_evidence(&h, &desired, &initial).unwrap();
        uncalibrated += usize::from(!f_test.coplanar);
        let xs = scene.points(&mut rng, 12, 0);
        let (initial, desired) = noisy(&scene, &xs, 1.0, &mut rng);
        let p = plan(&scene, &initial, &desired, None).unwrap();
        planar += usize::from(p.plane_evidence.unwrap().coplanar);
    }
    eprintln!("off the plane: {calibrated} with E, {uncalibrated} with F; planar {planar}");
    assert!(
        calibrated >= 95 && calibrated > uncalibrated,
        "{calibrated} / {uncalibrated}"
    );
    assert!(
        planar >= 98,
        "planar targets found coplanar: {planar} of 100"
    );
}

/// Points of the scene's plane folded about a line through their centroid: those beyond
/// it turn by `angle` onto a second face (the faces meet at π − angle).
pub(crate) fn two_faces(scene: &Scene, rng: &mut Rng, n: usize, angle: f64) -> Vec<V3> {
    let xs = scene.points(rng, n, 0);
    let c = xs.iter().fold(V3::zeros(), |s, x| s + x) / n as f64;
    let u = scene.normal.cross(&V3::new(0.3, 1.0, 0.0)).normalize();
    let w = scene.normal.cross(&u);
    let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(u), angle);
    xs.iter()
        .map(|x| {
            if (x - c).dot(&w) > 0.0 {
                c + turn * (x - c)
            } else {
                *x
            }
        })
        .collect()
}

/// `robust: {}` keeps the matches off the plane that F holds with it (plane and
/// parallax): 10 points on a plane and 10 off it, exact, keep all 20; a target of two
/// faces at 110°, one holding most of the points, keeps both faces and flags its four
/// mismatches.
#[test]
fn the_robust_loop_keeps_parallax_and_a_second_face() {
    use servopath::geometry::features::InlierThreshold;
    let mut rng = Rng::new(2031);
    let mut scenes = 0;
    let (mut kept, mut good, mut flagged) = (0usize, 0usize, 0usize);
    let mut exact_all = 0;
    while scenes < 30 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = off_plane(&scene, &mut rng, 10, 10);
        let faces = two_faces(&scene, &mut rng, 40, 70f64.to_radians());
        if !in_view(&scene, &xs) || !in_view(&scene, &faces) {
            continue;
        }
        scenes += 1;
        let k = Intrinsics::new(scene.k, "k").unwrap();
        // Parallax, exact: every match kept.
        let (initial, desired) = noisy(&scene, &xs, 0.0, &mut rng);
        let mut inp = input(&k, scene.normal, &initial, &desired, None);
        inp.robust = Some(InlierThreshold::Pixels(1.0));
        let p = features::plan(&inp).unwrap();
        exact_all += usize::from(p.inliers.iter().all(|&m| m));
        // Two faces, σ = 0.5 given as `noise_px`, the last four mismatched. (Estimated,
        // σ̂ is 2–9 times too large on two faces: the homography's errors hold the
        // second face's parallax, and F's are taken for a plane's overfit.)
        let (mut initial, desired) = noisy(&scene, &faces, 0.5, &mut rng);
        mismatch_last_four(&scene, &faces, &mut initial, &mut rng);
        let mut inp = input(&k, scene.normal, &initial, &desired, None);
        inp.robust = Some(InlierThreshold::FromNoise);
        inp.noise_px = Some(0.5);
        let p = features::plan(&inp).unwrap();
        kept += p.inliers[..36].iter().filter(|&&m| m).count();
        flagged += p.inliers[36..].iter().filter(|&&m| !m).count();
        good += 36;
    }
    eprintln!("parallax kept whole {exact_all} of 30; two faces: {kept} of {good} kept, {flagged} of 120 mismatches flagged");
    assert_eq!(exact_all, 30);
    assert!(kept as f64 >= 0.95 * good as f64, "{kept} of {good}");
    assert!(flagged >= 110, "{flagged} of 120");
}

/// What a detector gives: 200 matches whose noise differs from match to match (σᵢ
/// log-uniform in 0.1–1.5 px, as SIFT's grows with the keypoint's scale), with K. The
/// paired test decides from 40 matches on: a plane is coplanar in 30 of 30 scenes, and
/// 150 matches on the plane + 50 off it by 10–30 % of their depth are off it in 30 of 30.
#[test]
fn the_paired_test_lets_every_match_have_its_own_noise() {
    let mut rng = Rng::new(2026);
    let (mut flat, mut off, mut scenes) = (0, 0, 0);
    while scenes < 30 {
        let scene = Scene::visible(&mut rng, Class::General);
        let planar = scene.points(&mut rng, 200, 0);
        let parallax = off_plane(&scene, &mut rng, 150, 50);
        if !in_view(&scene, &planar) || !in_view(&scene, &parallax) {
            continue;
        }
        scenes += 1;
        for (xs, coplanar, count) in [(&planar, true, &mut flat), (&parallax, false, &mut off)] {
            let sigmas: Vec<f64> = (0..xs.len())
                .map(|_| 0.1 * 15f64.powf(rng.unit()))
                .collect();
            let mut image = |t: f64| -> Vec<Vector2<f64>> {
                xs.iter()
                    .zip(&sigmas)
                    .map(|(x, s)| {
                        let [u, v] = scene.project(x, t);
                        Vector2::new(u + s * rng.gauss(), v + s * rng.gauss())
                    })
                    .collect()
            };
            let (initial, desired) = (image(0.0), image(1.0));
            let p = plan(&scene, &initial, &desired, None).unwrap();
            let e = p.plane_evidence.expect("plane evidence");
            assert_eq!(e.test, PlaneTest::PairedCalibrated);
            *count += usize::from(e.coplanar == coplanar);
        }
    }
    eprintln!("coplanar found coplanar {flat} of 30, off the plane found off {off} of 30");
    assert_eq!(flat, 30);
    assert_eq!(off, 30);
}

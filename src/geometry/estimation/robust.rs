//! Robust estimation (docs/MATH.md, "Outliers"): MSAC on H and on F (plane and parallax,
//! or F alone) at thresholds from the caller or from the noise scale
//! ([`noise_scale`](super::noise_scale)), the inlier mask refitted.

use super::consensus::{kept, msac, subset, RANSAC_MAX_ITERATIONS};
use super::epipolar::{determined, fit_fundamental, fundamental_minimal, sampson_distance};
use super::five_point::essential_inliers;
use super::homography::{estimate_homography, homography_minimal, homography_sampson_squared};
use super::linear::{transfer_error, Point};
use super::noise_scale::{robust_noise, CHI2_1, CHI2_2};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::rotation::skew;

/// The inlier threshold of robust estimation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InlierThreshold {
    /// The caller's, on the transfer error in the initial image (px).
    Pixels(f64),
    /// From the noise the matches show (docs/MATH.md, "Outliers"): σ̂ by least quantile
    /// of squares, the thresholds the 99.9 % radii of the Sampson errors at σ̂.
    FromNoise,
}

/// What robust estimation used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustReport {
    /// The threshold of the model whose mask was taken (px): the caller's, or the 99.9 %
    /// radius at σ̂ of its Sampson error (3.72 σ̂ for H, 3.29 σ̂ for F).
    pub threshold_px: f64,
    /// σ̂ by least quantile of squares, when the threshold came from it.
    pub noise_px: Option<f64>,
    /// Matches that repeat an earlier one exactly (both positions), merged into it for
    /// the estimation; each is reported as its original is.
    pub merged: usize,
    /// The model whose mask was taken.
    pub model: RobustModel,
}

/// What robust estimation found: the inlier mask and what it used; with K, the
/// calibrated F it fitted (the one its mask was narrowed to, or, where it took the
/// plane's mask, the one it tried the matches off the plane with: the plane test starts
/// from it and draws no fives); where it kept a plane and parallax, that plane's matches
/// (the dominant plane a virtual plane's three points come from, which then needs no
/// MSAC again); and where it took the plane's mask, the homography refitted to that very
/// mask (not fitted again).
#[derive(Debug, Clone)]
pub struct RobustFit {
    pub mask: Vec<bool>,
    pub report: RobustReport,
    pub calibrated: Option<Mat3>,
    pub plane: Option<Vec<bool>>,
    pub homography: Option<Mat3>,
}

/// The model robust estimation took the inliers of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobustModel {
    /// One homography: the matches of a plane.
    Homography,
    /// A plane and the matches one F holds with it: a second
    /// face, or points off the plane.
    PlaneAndParallax,
    /// F alone, the plane holding fewer than half of the matches.
    Fundamental,
}

/// H-MSAC iterations when F-MSAC can take over.
const H_ITERATIONS_WITH_F_FALLBACK: usize = 500;

/// Matches the noise estimate of robust estimation needs (LMedS on H: 4-point samples,
/// and a median that 50 % of outliers cannot move).
pub const MIN_POINTS_FOR_NOISE: usize = 8;

/// The factor a derived threshold widens by in one step ([`widened`]).
const TAIL_STEP: f64 = 3.0;

/// The fewest matches a tail is read from ([`widened`]): below, a few mismatches a few τ
/// off look like one.
const MIN_TAIL_MATCHES: usize = 40;

/// Widening steps at most: 9 × the 99.9 % radius at σ̂.
const MAX_WIDENINGS: usize = 2;

/// Widening steps of an epipolar band at most (3 ×): it holds mismatches in proportion to
/// its width, and one 9 × as wide let 6–10 pass for parallax on planes (bench/sift.py).
const MAX_BAND_WIDENINGS: usize = 1;

/// Robust inlier mask: MSAC on the homography; when it explains fewer than half of the
/// points and there are ≥ 8, MSAC on the fundamental matrix (Sampson distance). With the
/// caller's threshold the homography's residual is the transfer error; with one from
/// σ̂, both models' Sampson errors, against their 99.9 % radii. `plane_points` (indices
/// into these matches) off the homography's plane make F's support enough to keep, and
/// those the mask leaves out are put back within 3 × the threshold of the model refitted
/// to the mask.
/// With K (`k`: K and K⁻¹), an F's mask is narrowed to the calibrated F's
/// ([`essential_inliers`]), and support off the plane needs no share of the others.
pub fn robust_inliers(
    desired: &[Point],
    initial: &[Point],
    threshold: InlierThreshold,
    noise_px: Option<f64>,
    plane_points: Option<[usize; 3]>,
    k: Option<(&Mat3, &Mat3)>,
    deadline: Deadline,
) -> Result<RobustFit> {
    let mut fit = robust_mask(
        desired,
        initial,
        threshold,
        noise_px,
        plane_points,
        k,
        deadline,
    )?;
    if let Some(p) = plane_points {
        let count = |m: &[bool]| m.iter().filter(|&&x| x).count();
        let before = count(&fit.mask);
        fit.mask = vouched(
            std::mem::take(&mut fit.mask),
            p,
            &fit.report,
            desired,
            initial,
        );
        // Plane points put back: the homography was fitted without them.
        if count(&fit.mask) != before {
            fit.homography = None;
        }
    }
    Ok(fit)
}

/// A match's distance to a homography as the robust loop measures it: the Sampson error
/// when the threshold comes from the noise (its χ² radius is in those units), else the
/// transfer error the caller's pixels are on.
fn homography_residual(g: &Mat3, desired: &Point, initial: &Point, from_noise: bool) -> f64 {
    if from_noise {
        homography_sampson_squared(g, desired, initial).sqrt()
    } else {
        transfer_error(g, desired, initial)
    }
}

/// The caller's plane points that `mask` left out put back where the model refitted to
/// it puts them within one tail step ([`TAIL_STEP`] ×) of its threshold: the caller
/// vouches for them, and a detector's errors reach past any band (bench/sift.py: a true
/// match 2.3 px off F against a 1.6 px band). Farther off, they stay outliers.
fn vouched(
    mut mask: Vec<bool>,
    plane_points: [usize; 3],
    report: &RobustReport,
    desired: &[Point],
    initial: &[Point],
) -> Vec<bool> {
    if plane_points.iter().all(|&j| mask[j]) {
        return mask;
    }
    let (d, i) = (kept(desired, &mask), kept(initial, &mask));
    let residual: Box<dyn Fn(usize) -> f64> = match report.model {
        RobustModel::Homography => match estimate_homography(&d, &i) {
            Ok(g) => Box::new(move |j| {
                homography_residual(&g, &desired[j], &initial[j], report.noise_px.is_some())
            }),
            Err(_) => return mask,
        },
        _ => match fit_fundamental(&d, &i) {
            Ok((f, _)) => Box::new(move |j| sampson_distance(&f, &desired[j], &initial[j])),
            Err(_) => return mask,
        },
    };
    for j in plane_points {
        if residual(j) <= TAIL_STEP * report.threshold_px {
            mask[j] = true;
        }
    }
    mask
}

/// [`robust_inliers`] before the caller's plane points are vouched for.
fn robust_mask(
    desired: &[Point],
    initial: &[Point],
    threshold: InlierThreshold,
    noise_px: Option<f64>,
    plane_points: Option<[usize; 3]>,
    k: Option<(&Mat3, &Mat3)>,
    deadline: Deadline,
) -> Result<RobustFit> {
    let n = desired.len();
    // With K, an F's mask is the calibrated F's (five_point::essential_inliers).
    let calibrated = |found: Refit| {
        let (mask, tau) = (&found.mask, found.threshold);
        match k.and_then(|k| essential_inliers(desired, initial, mask, tau, k, deadline)) {
            Some((mask, f)) => Refit {
                mask,
                calibrated: Some(f),
                ..found
            },
            None => found,
        }
    };
    // The caller's threshold, or the 99.9 % radii of both models' Sampson errors at σ̂.
    let (tau_h, tau_f, noise) = match (threshold, noise_px) {
        (InlierThreshold::Pixels(t), _) => (t, t, None),
        // The caller's noise (checked > 0 with the input) needs no estimate, at any n.
        (InlierThreshold::FromNoise, Some(sigma)) => (
            CHI2_2.2.sqrt() * sigma,
            CHI2_1.2.sqrt() * sigma,
            Some(sigma),
        ),
        (InlierThreshold::FromNoise, None) => {
            if n < MIN_POINTS_FOR_NOISE {
                return Err(GeometryError::invalid(
                    "robust.threshold_px",
                    format!(
                        "without a threshold the noise is estimated from the matches, which \
                         needs at least {MIN_POINTS_FOR_NOISE} of them ({n} given): give \
                         `threshold_px`, or the noise as `noise_px`"
                    ),
                ));
            }
            let sigma = robust_noise(desired, initial, deadline);
            deadline.check()?;
            let sigma = sigma.ok_or_else(|| {
                GeometryError::degenerate("points", "robust estimation found no homography")
            })?;
            (
                CHI2_2.2.sqrt() * sigma,
                CHI2_1.2.sqrt() * sigma,
                Some(sigma),
            )
        }
    };
    let noise_px = noise;
    let mut report = RobustReport {
        threshold_px: tau_h,
        noise_px,
        merged: 0,
        model: RobustModel::Homography,
    };
    let fit_h = |s: &[usize]| {
        let (d, p) = subset(desired, initial, s);
        homography_minimal(&d, &p)
    };
    // With ≥ 8 points F-MSAC follows when the plane explains less than half of them, so
    // H-MSAC needs only enough iterations for ≥ 40 % inliers (267 at 99.9 % confidence).
    let h_iterations = if n >= 8 {
        H_ITERATIONS_WITH_F_FALLBACK
    } else {
        RANSAC_MAX_ITERATIONS
    };
    let h_residual =
        |g: &Mat3, j: usize| homography_residual(g, &desired[j], &initial[j], noise_px.is_some());
    let h_mask = msac(n, 4, h_iterations, tau_h, fit_h, h_residual, deadline);
    deadline.check()?;
    let h_mask = h_mask.ok_or_else(|| {
        GeometryError::degenerate("points", "robust estimation found no homography")
    })?;
    // A derived threshold follows the errors' tail (σ̂ is their core's scale).
    let derived = noise_px.is_some();
    let (h_refit, h_model) = refit_mask(
        h_mask,
        desired,
        initial,
        |d, i| estimate_homography(d, i).ok(),
        h_residual,
        (tau_h, derived.then_some(2)),
    );
    let h_mask = &h_refit.mask;
    report.threshold_px = h_refit.threshold;
    let h_count = h_mask.iter().filter(|m| **m).count();
    // With K, the calibrated F of the matches the plane holds with those off it that
    // were tried as parallax: where the plane's mask is taken, it starts the plane test.
    let mut tried_calibrated = None;
    // The plane holds most matches but 8 or more lie off it: those that one F holds
    // with the plane are a second face, or parallax (F-MSAC below runs only when the
    // plane holds fewer than half).
    if h_count * 2 >= n && n - h_count >= 8 {
        let tau = (tau_f, derived);
        let found = plane_and_parallax(desired, initial, (h_mask, h_model), tau, deadline);
        // The caller's plane points off the plane found are a second face: F (or the
        // calibrated F) holding them is evidence enough, however many mismatches lie off
        // both faces; they are then kept, though E's narrower band may drop one to noise.
        let off_and_held = |mask: &[bool]| {
            plane_points.filter(|p| p.iter().any(|&j| !h_mask[j]) && p.iter().all(|&j| mask[j]))
        };
        let held_by_f = found.as_ref().and_then(|f| off_and_held(&f.mask));
        let found = found.map(calibrated);
        deadline.check()?;
        if let Some(found) = &found {
            tried_calibrated = found.calibrated;
        }
        if let Some(mut found) = found {
            let second_face = held_by_f.or_else(|| off_and_held(&found.mask));
            let mask = &found.mask;
            // Support beyond the plane and the pair that made F (which F always holds):
            // at least MIN_PARALLAX_INLIERS, and half of the others off the plane, or a
            // quarter (any share with K: E has dropped F's chance) and clearly more than
            // mismatches put in F's band by chance.
            let count = mask.iter().filter(|m| **m).count();
            let (extra, others) = (count.saturating_sub(h_count + 2), n - h_count - 2);
            let beyond_chance = || {
                let fit = (&mask[..], found.calibrated.as_ref());
                let chance = chance_in_band(desired, initial, h_mask, fit, found.threshold);
                (4 * extra >= others || k.is_some())
                    && extra as f64 > 2.0 * chance + 3.0
                    && second_plane(desired, initial, h_mask, mask, found.threshold, deadline)
            };
            if second_face.is_some()
                || extra >= MIN_PARALLAX_INLIERS && (2 * extra >= others || beyond_chance())
            {
                for j in second_face.into_iter().flatten() {
                    found.mask[j] = true;
                }
                report.threshold_px = found.threshold;
                report.model = RobustModel::PlaneAndParallax;
                return Ok(RobustFit {
                    mask: found.mask,
                    report,
                    calibrated: found.calibrated,
                    plane: Some(h_mask.clone()),
                    homography: None,
                });
            }
        }
        deadline.check()?;
    }
    // The plane's mask is the answer at most once: taken, not copied.
    let homography = move |report, calibrated| RobustFit {
        mask: h_refit.mask,
        report,
        calibrated,
        plane: None,
        homography: h_model,
    };
    if h_count * 2 >= n || n < 8 {
        return Ok(homography(report, tried_calibrated));
    }
    let f_mask = f_inliers(desired, initial, (tau_f, derived), deadline).map(calibrated);
    deadline.check()?;
    match f_mask {
        Some(f) if f.mask.iter().filter(|x| **x).count() > h_count => {
            report.threshold_px = f.threshold;
            report.model = RobustModel::Fundamental;
            Ok(RobustFit {
                mask: f.mask,
                report,
                calibrated: f.calibrated,
                plane: None,
                homography: None,
            })
        }
        Some(f) => Ok(homography(report, f.calibrated)),
        None => Ok(homography(report, None)),
    }
}

/// The matches of the plane that holds the most of them, by MSAC of the homography at
/// `tau` px of transfer error (refitted); `None` where no sample gave one.
pub fn dominant_plane(
    desired: &[Point],
    initial: &[Point],
    tau: f64,
    deadline: Deadline,
) -> Option<Vec<bool>> {
    let fit = |s: &[usize]| {
        let (d, p) = subset(desired, initial, s);
        homography_minimal(&d, &p)
    };
    let residual = |g: &Mat3, j: usize| transfer_error(g, &desired[j], &initial[j]);
    let mask = msac(
        desired.len(),
        4,
        H_ITERATIONS_WITH_F_FALLBACK,
        tau,
        fit,
        residual,
        deadline,
    )?;
    let refit = |d: &[Point], i: &[Point]| estimate_homography(d, i).ok();
    Some(
        refit_mask(mask, desired, initial, refit, residual, (tau, None))
            .0
            .mask,
    )
}

/// Matches beyond the plane's and the pair's that F must hold for the robust loop to keep
/// them (with the pair, the 8 an F needs): a mismatch falls within an epipolar band by
/// chance far more often than within a homography's disc.
const MIN_PARALLAX_INLIERS: usize = 6;

/// Plane and parallax (the degeneracy DEGENSAC repairs): F = [e0]× H of the plane's
/// homography, e0 where the parallax lines (H x*) × x0 of two matches off the plane meet,
/// by MSAC over pairs of them; the mask of F refitted on all the matches, at `tau` on
/// the Sampson distance. A target of two faces, one holding most matches, keeps both.
fn plane_and_parallax(
    desired: &[Point],
    initial: &[Point],
    (h_mask, h): (&[bool], Option<Mat3>),
    (tau, tails): (f64, bool),
    deadline: Deadline,
) -> Option<Refit> {
    // The plane's homography: the refit's, where it was fitted to this mask.
    let h = match h {
        Some(h) => h,
        None => estimate_homography(&kept(desired, h_mask), &kept(initial, h_mask)).ok()?,
    };
    let off: Vec<usize> = (0..desired.len()).filter(|&j| !h_mask[j]).collect();
    let homogeneous = |p: &Point| Vec3::new(p.x, p.y, 1.0);
    let parallax = |j: usize| (h * homogeneous(&desired[j])).cross(&homogeneous(&initial[j]));
    let fit = |s: &[usize]| {
        let e = parallax(off[s[0]]).cross(&parallax(off[s[1]]));
        let f = skew(&e) * h;
        let norm = f.norm();
        (norm > 0.0 && norm.is_finite()).then(|| f / norm)
    };
    let residual = |f: &Mat3, j: usize| sampson_distance(f, &desired[off[j]], &initial[off[j]]);
    let found = msac(
        off.len(),
        2,
        PARALLAX_ITERATIONS,
        tau,
        fit,
        residual,
        deadline,
    )?;
    let mut mask = h_mask.to_vec();
    for (j, &keep) in off.iter().zip(&found) {
        mask[*j] = keep;
    }
    Some(refit_f_mask(mask, desired, initial, (tau, tails)))
}

/// Whether one homography holds at least half of the matches `mask` keeps off the plane
/// (`h_mask`) within `tau` px: a second face, where mismatches in F's band fit none.
fn second_plane(
    desired: &[Point],
    initial: &[Point],
    h_mask: &[bool],
    mask: &[bool],
    tau: f64,
    deadline: Deadline,
) -> bool {
    let extra: Vec<usize> = (0..desired.len())
        .filter(|&j| mask[j] && !h_mask[j])
        .collect();
    let (d, i) = subset(desired, initial, &extra);
    dominant_plane(&d, &i, tau, deadline)
        .is_some_and(|m| 2 * m.iter().filter(|&&x| x).count() >= extra.len())
}

/// How many of the matches off the plane (`h_mask`) the band of half-width `tau` of the F
/// of `mask` (the calibrated F that made it, where there is one, else fitted to it)
/// would hold by chance: mismatches spread their epipolar distances evenly over tens of
/// pixels, so the count of those in (2τ, 10τ] over 8.
fn chance_in_band(
    desired: &[Point],
    initial: &[Point],
    h_mask: &[bool],
    (mask, calibrated): (&[bool], Option<&Mat3>),
    tau: f64,
) -> f64 {
    let f = match calibrated {
        Some(f) => *f,
        None => match fit_fundamental(&kept(desired, mask), &kept(initial, mask)) {
            Ok((f, _)) => f,
            Err(_) => return f64::INFINITY,
        },
    };
    let far = (0..desired.len())
        .filter(|&j| !h_mask[j] && !mask[j])
        .map(|j| sampson_distance(&f, &desired[j], &initial[j]))
        .filter(|r| *r > 2.0 * tau && *r <= 10.0 * tau)
        .count();
    far as f64 / 8.0
}

/// An F mask refitted ([`refit_mask`]) at `tau` on the Sampson distance, widened to the
/// errors' tail when `tails`.
fn refit_f_mask(
    mask: Vec<bool>,
    desired: &[Point],
    initial: &[Point],
    (tau, tails): (f64, bool),
) -> Refit {
    let f_residual = |f: &Mat3, j: usize| sampson_distance(f, &desired[j], &initial[j]);
    refit_mask(
        mask,
        desired,
        initial,
        |d, i| fit_fundamental(d, i).and_then(determined).ok(),
        f_residual,
        (tau, tails.then_some(1)),
    )
    .0
}

/// Pairs tried by [`plane_and_parallax`] at most (a third of the matches off the plane
/// being parallax needs 59 at 99.9 %).
const PARALLAX_ITERATIONS: usize = 200;

/// F-MSAC's mask at threshold `tau` on the Sampson distance, refitted ([`refit_mask`],
/// widened when `tails`).
fn f_inliers(
    desired: &[Point],
    initial: &[Point],
    (tau, tails): (f64, bool),
    deadline: Deadline,
) -> Option<Refit> {
    let n = desired.len();
    let fit_f = |s: &[usize]| {
        let (d, p) = subset(desired, initial, s);
        fundamental_minimal(&d, &p)
    };
    let f_residual = |f: &Mat3, j: usize| sampson_distance(f, &desired[j], &initial[j]);
    let mask = msac(
        n,
        8,
        RANSAC_MAX_ITERATIONS,
        tau,
        fit_f,
        f_residual,
        deadline,
    )?;
    Some(refit_f_mask(mask, desired, initial, (tau, tails)))
}

/// A refitted mask: the matches within `threshold` of the refitted model, and with K the
/// calibrated F it was narrowed to ([`essential_inliers`]).
struct Refit {
    mask: Vec<bool>,
    threshold: f64,
    calibrated: Option<Mat3>,
}

/// MSAC's mask is that of its best minimal sample, whose model carries the noise of 4
/// or 8 matches: the model refitted to the mask's matches, and the mask of that model,
/// up to three times (the first may widen the threshold, [`widened`]), kept while it does not
/// shrink. With the model fitted to the mask returned, where the last pass fitted one.
fn refit_mask<M>(
    mut mask: Vec<bool>,
    desired: &[Point],
    initial: &[Point],
    fit: impl Fn(&[Point], &[Point]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    (start, tails): (f64, Option<i32>),
) -> (Refit, Option<M>) {
    let mut threshold = start;
    let mut fitted = None;
    for pass in 0..3 {
        let (d, i) = (kept(desired, &mask), kept(initial, &mask));
        let Some(model) = fit(&d, &i) else { break };
        let r: Vec<f64> = (0..mask.len()).map(|j| residual(&model, j)).collect();
        // Once, after the first refit: as far as the errors' tail reaches.
        if let (0, Some(dims)) = (pass, tails) {
            threshold = widened(&r, threshold, dims);
        }
        let next: Vec<bool> = r.iter().map(|&v| v <= threshold).collect();
        let count = |m: &[bool]| m.iter().filter(|&&x| x).count();
        // Shrunk, or a fixed point (its refit would be this model again).
        if count(&next) < count(&mask) || next == mask {
            fitted = Some(model);
            break;
        }
        mask = next;
    }
    let refit = Refit {
        mask,
        threshold,
        calibrated: None,
    };
    (refit, fitted)
}

/// A threshold derived from σ̂ widened to the tail of the errors (docs/MATH.md,
/// "Outliers"): σ̂ is the scale of their core, and a detector's spread to several times
/// it. A step to 3 τ is taken while the annulus (τ, 3 τ] of the residuals `r` holds
/// clearly more matches than the mismatches' background, read off the next annulus
/// (3 τ, 9 τ] scaled by area (`dims` 2, a homography's disc) or width (1, F's band),
/// and its inner half (τ, √3 τ] at least as many as its outer half; from
/// [`MIN_TAIL_MATCHES`] matches on.
fn widened(r: &[f64], tau: f64, dims: i32) -> f64 {
    if r.len() < MIN_TAIL_MATCHES {
        return tau;
    }
    let mut t = tau;
    let steps = if dims == 2 {
        MAX_WIDENINGS
    } else {
        MAX_BAND_WIDENINGS
    };
    for _ in 0..steps {
        let within = |lo: f64, hi: f64| r.iter().filter(|&&v| v > lo && v <= hi).count() as f64;
        let mid = TAIL_STEP.sqrt() * t;
        let (inner, outer) = (within(t, mid), within(mid, TAIL_STEP * t));
        let far = within(TAIL_STEP * t, TAIL_STEP * TAIL_STEP * t);
        // A tail falls off from the core outwards; mismatches a few τ off do not.
        if inner + outer <= 2.0 * far / TAIL_STEP.powi(dims) + 3.0 || inner < outer {
            break;
        }
        t *= TAIL_STEP;
    }
    t
}

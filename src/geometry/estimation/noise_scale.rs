//! The noise the matches show (docs/MATH.md, "Outliers"): σ̂ by least quantile of
//! squares of the homography's and F's Sampson errors, which robust estimation derives
//! its thresholds from when the caller gives none.

use super::consensus::{kept, lqs, lqs_iterations, spread, subset};
use super::epipolar::{
    determined, fit_fundamental, fundamental_linear, fundamental_minimal, sampson_distance,
};
use super::homography::{estimate_homography, homography_minimal, homography_sampson_squared};
use super::linear::Point;
use crate::geometry::deadline::Deadline;
use crate::geometry::linalg::Mat3;

#[cfg(test)]
thread_local! {
    /// How many times this thread fitted the noise model ([`robust_noise`]): the
    /// uncertainty tests count that replans reuse it.
    pub static NOISE_FITS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// χ² quantiles of χ²(2) and χ²(1): at the LQS quantile, the median, and 99.9 %.
pub const CHI2_2: (f64, f64, f64) = (0.713_350, 1.386_294, 13.815_511);

pub const CHI2_1: (f64, f64, f64) = (0.148_472, 0.454_936, 10.827_566);

/// The most F's σ falls below the noise on a plane's matches, as a factor (6.6 seen).
const OVERFIT_RATIO: f64 = 8.0;

/// The most refining F may lower σ_f by from [`LQS_POOL`] matches on, as a factor (2.5
/// seen over bench/sift.py's 75 scenes, 1.31 over 300 synthetic ones of 150–220 matches;
/// below 150, up to 24, and F is always refined): where the linear F's σ_f is above this
/// many times [`OVERFIT_RATIO`]'s bound, the refined one cannot bound σ̂ either.
const REFINE_MARGIN: f64 = 4.0;

/// The quantile least-quantile-of-squares minimizes over the matches outside a sample:
/// below the median, since an 8-point sample of 16 matches with 4 mismatches leaves
/// half of the other 8 wrong.
const LQS_QUANTILE: f64 = 0.3;

/// Matches per sample point from which [`lqs_sigma`] takes its own matches' median.
const HELD_PER_SAMPLE: usize = 2;
/// A fit of a model to matches (desired, initial), `None` where they give none.
type Fit<'a, M> = &'a dyn Fn(&[Point], &[Point]) -> Option<M>;

/// Refits of [`lqs_sigma`]'s mask at most.
const CONCENTRATION_STEPS: usize = 3;

/// The smallest σ̂ a threshold is derived from: exact matches give a σ̂ of rounding.
const MIN_NOISE_PX: f64 = 0.005;

/// The share of inliers least quantile of squares assumes when nothing says more: half.
const LQS_INLIERS: f64 = 0.5;

/// The fewest inliers F's LQS assumes from [`LQS_POOL`] matches on: 78 8-point samples.
const MIN_LQS_F_INLIERS: f64 = 0.7;

/// The most F's least quantile of squares takes from the homography's inlier share:
/// 25 8-point samples at 80 %, however many more H holds.
const MAX_LQS_INLIERS: f64 = 0.8;

/// The most matches least quantile of squares scores each sample on ([`lqs_sigma`]).
const LQS_POOL: usize = 150;

/// Confidence that least quantile of squares drew one all-inlier sample.
const LQS_CONFIDENCE: f64 = 0.99;

/// σ of one model by least quantile of squares (its squared errors `error`, minimal
/// samples of `sample_size` fitted by `fit`): the matches within the 99.9 % radius of the
/// best quantile's scale, the model fitted to them (`concentrate`) and the mask within
/// the 99.9 % radius of its median error, redone while the mask shrinks
/// ([`CONCENTRATION_STEPS`] times at most); then σ = √(Σ r² / dof) over the matches
/// within that radius of the last model, or of the one `refine` fits to the last mask
/// (where `concentrate` is a linear fit, and that σ is below the bound given with it),
/// dof = `per_match` · m − `params`. That median
/// is of the model's own matches (of all the matches', a mismatch's or another face's
/// error once the plane holds fewer than half: two faces made σ_h 6–11 px against
/// 0.2–0.3), or of all when those are fewer than [`HELD_PER_SAMPLE`] per sample point.
#[allow(clippy::too_many_arguments)]
fn lqs_sigma<M>(
    desired: &[Point],
    initial: &[Point],
    sample_size: usize,
    (quantile_chi2, median_chi2, inlier_chi2): (f64, f64, f64),
    (per_match, params): (f64, f64),
    fit: impl Fn(&[Point], &[Point]) -> Option<M>,
    (concentrate, refine): (Fit<'_, M>, Option<(Fit<'_, M>, f64)>),
    error: impl Fn(&M, usize) -> f64,
    (inliers, deadline): (f64, Deadline),
) -> Option<(f64, f64)> {
    let n = desired.len();
    // The scale, not the model, is what LQS gives: a spread pool of the matches shows it
    // as well as all of them, at a fraction of the cost on a detector's hundreds.
    let pool = spread(n, LQS_POOL);
    let (m0, first) = lqs(
        pool.len(),
        sample_size,
        lqs_iterations(sample_size, LQS_CONFIDENCE, inliers),
        LQS_QUANTILE,
        |s| {
            let s: Vec<usize> = s.iter().map(|&k| pool[k]).collect();
            let (d, i) = subset(desired, initial, &s);
            fit(&d, &i)
        },
        |m, k| error(m, pool[k]).sqrt(),
        deadline,
    )?;
    // The refits below cost O(n) each: none once the deadline has passed.
    if deadline.passed() {
        return None;
    }
    let mut bound = m0 / quantile_chi2 * inlier_chi2;
    let mut mask: Vec<bool> = (0..n).map(|j| error(&first, j) <= bound).collect();
    let mut model = first;
    // The 99.9 % radius of the median error of `model`'s matches `mask` (all's is a
    // mismatch's or another face's once they are fewer than half), unless a sample's few:
    // their refit fits their noise. With the squared errors.
    let radius = |model: &M, mask: &[bool]| -> Option<(f64, Vec<f64>)> {
        let r2: Vec<f64> = (0..n).map(|j| error(model, j)).collect();
        let held = mask.iter().filter(|&&m| m).count();
        let mut sorted: Vec<f64> = if held < HELD_PER_SAMPLE * sample_size {
            r2.clone()
        } else {
            let of_held = r2.iter().zip(mask).filter(|(_, m)| **m);
            of_held.map(|(v, _)| *v).collect()
        };
        if sorted.is_empty() {
            return None;
        }
        let mid = sorted.len() / 2;
        let median = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
        Some((median / median_chi2 * inlier_chi2, r2))
    };
    // Refitted (by the linear fit, which shows the mask as well), and the mask taken again
    // within that radius, while it shrinks (a few times at most): the first may reach
    // onto a second face.
    let mut r2 = Vec::new();
    for step in 0..CONCENTRATION_STEPS {
        if step > 0 && deadline.passed() {
            return None;
        }
        model = concentrate(&kept(desired, &mask), &kept(initial, &mask)).unwrap_or(model);
        (bound, r2) = radius(&model, &mask)?;
        let next: Vec<bool> = r2.iter().map(|&v| v <= bound).collect();
        let held = mask.iter().filter(|&&m| m).count();
        let count = next.iter().filter(|&&m| m).count();
        if step > 0 && count >= held || count < HELD_PER_SAMPLE * sample_size {
            break;
        }
        mask = next;
    }
    let sigma_of = |r2: &[f64], bound: f64| {
        let (sum, count) = r2
            .iter()
            .filter(|&&v| v <= bound)
            .fold((0.0f64, 0.0f64), |(s, c), v| (s + v, c + 1.0));
        ((sum / (per_match * count - params).max(1.0)).sqrt(), count)
    };
    let (mut sigma, mut count) = sigma_of(&r2, bound);
    // σ from the model refined on the last mask, where the concentration's is linear and
    // its σ is below the caller's `below` (above, the refined one would not be either).
    if let Some((refine, _)) = refine.filter(|(_, below)| sigma < *below) {
        let model = refine(&kept(desired, &mask), &kept(initial, &mask)).unwrap_or(model);
        (bound, r2) = radius(&model, &mask)?;
        (sigma, count) = sigma_of(&r2, bound);
    }
    sigma.is_finite().then_some((sigma, count / n as f64))
}

/// The noise the matches show, robustly (docs/MATH.md, "Outliers"): σ_h of the
/// homography's Sampson errors, and with more than 8 matches σ_f of F's ([`lqs_sigma`]).
/// The noise lies between: parallax raises σ_h, and F fits a plane's matches too well,
/// which lowers σ_f (to 1/6.6 of σ_h on planes in the tests). So σ̂ is σ_h, but at most
/// [`OVERFIT_RATIO`] σ_f: off a plane, where σ_h is the parallax's, the thresholds are
/// then a few times the noise's instead of the parallax's.
pub(super) fn robust_noise(
    desired: &[Point],
    initial: &[Point],
    deadline: Deadline,
) -> Option<f64> {
    #[cfg(test)]
    NOISE_FITS.with(|c| c.set(c.get() + 1));
    let n = desired.len();
    let h_error = |g: &Mat3, j: usize| homography_sampson_squared(g, &desired[j], &initial[j]);
    let (sigma_h, share_h) = lqs_sigma(
        desired,
        initial,
        4,
        CHI2_2,
        (2.0, 8.0),
        homography_minimal,
        (&|d, i| estimate_homography(d, i).ok(), None),
        h_error,
        (LQS_INLIERS, deadline),
    )?;
    // F holds H's matches and every face: on a detector's hundreds (2–10 % wrong) 70 % at
    // least, sparing most of 1,177 8-point samples (fewer matches cost little); with more
    // mismatches σ_f may come out large, and then bounds nothing.
    let share_f = if n >= LQS_POOL {
        share_h.clamp(MIN_LQS_F_INLIERS, MAX_LQS_INLIERS)
    } else {
        LQS_INLIERS
    };
    let refine_below = if n >= LQS_POOL {
        REFINE_MARGIN * sigma_h / OVERFIT_RATIO
    } else {
        f64::INFINITY
    };
    let linear_f = |d: &[Point], i: &[Point]| fundamental_linear(d, i).and_then(determined).ok();
    let sigma_f = (n > 8 && !deadline.passed())
        .then(|| {
            lqs_sigma(
                desired,
                initial,
                8,
                CHI2_1,
                (1.0, 7.0),
                fundamental_minimal,
                (
                    &linear_f,
                    Some((
                        &|d, i| fit_fundamental(d, i).and_then(determined).ok(),
                        refine_below,
                    )),
                ),
                |f, j| sampson_distance(f, &desired[j], &initial[j]).powi(2),
                (share_f, deadline),
            )
        })
        .flatten()
        .map(|(sigma, _)| sigma);
    let sigma = sigma_f.map_or(sigma_h, |f| sigma_h.min(OVERFIT_RATIO * f));
    Some(sigma.max(MIN_NOISE_PX))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::linalg::Vec3;
    use crate::geometry::path::rotation::exp_so3;

    /// `n` matches at about `sigma` px (a sum of uniforms), a tenth of them 30 px off; on
    /// one plane, or at depths 2–3 m.
    fn matches(n: usize, sigma: f64, planar: bool, seed: u64) -> (Vec<Point>, Vec<Point>) {
        let mut state = seed;
        let mut unit = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let r = exp_so3(&Vec3::new(0.05, -0.1, 0.08));
        let t = Vec3::new(0.2, 0.05, 0.04);
        let k = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        let (mut desired, mut initial) = (Vec::new(), Vec::new());
        for j in 0..n {
            let (u, v) = (unit() - 0.5, unit() - 0.5);
            let z = if planar { 2.0 + 0.5 * u } else { 2.0 + unit() };
            let x = Vec3::new(u * z, v * z, z);
            let (a, b) = (k * x, k * (r * x + t));
            let mut noise = || sigma * (unit() + unit() + unit() - 1.5) * 2.0;
            let wrong = if j % 10 == 3 { 30.0 } else { 0.0 };
            desired.push(Point::new(a.x / a.z + noise(), a.y / a.z + noise()));
            initial.push(Point::new(b.x / b.z + wrong + noise(), b.y / b.z + noise()));
        }
        (desired, initial)
    }

    /// REFINE_MARGIN's premise: from LQS_POOL matches on, σ_f of the refined F is above
    /// 1 / REFINE_MARGIN of the linear F's. 12 scenes of 150–400 matches, planar and not,
    /// σ = 0.3–1 px, 10 % mismatched (at 1.19 × at most; at 12–30 matches it fails).
    #[test]
    fn refining_f_lowers_its_sigma_by_less_than_the_margin() {
        let fit_f = |d: &[Point], i: &[Point]| fit_fundamental(d, i).and_then(determined).ok();
        let linear_f =
            |d: &[Point], i: &[Point]| fundamental_linear(d, i).and_then(determined).ok();
        let mut worst = 1.0f64;
        for (scene, (n, sigma, planar)) in [150, 250, 400]
            .into_iter()
            .flat_map(|n| {
                [
                    (n, 0.3, true),
                    (n, 1.0, true),
                    (n, 0.3, false),
                    (n, 1.0, false),
                ]
            })
            .enumerate()
        {
            let (desired, initial) = matches(n, sigma, planar, 11 + scene as u64);
            let sigma_f = |below: f64| {
                lqs_sigma(
                    &desired,
                    &initial,
                    8,
                    CHI2_1,
                    (1.0, 7.0),
                    fundamental_minimal,
                    (&linear_f, Some((&fit_f, below))),
                    |f, j| sampson_distance(f, &desired[j], &initial[j]).powi(2),
                    (MIN_LQS_F_INLIERS, Deadline::NONE),
                )
                .map(|(s, _)| s)
                .unwrap()
            };
            let (linear, refined) = (sigma_f(0.0), sigma_f(f64::INFINITY));
            worst = worst.max(linear / refined);
            assert!(
                linear < REFINE_MARGIN * refined,
                "scene {scene}: {linear} against {refined} refined"
            );
        }
        eprintln!("refining F lowered σ_f by {worst:.3} × at most");
    }
}

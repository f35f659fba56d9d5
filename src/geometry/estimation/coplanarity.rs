//! Plane or not, decided by the data (docs/MATH.md, "Plane or not"): a test of the
//! homography model against the epipolar model on the same matches, with the noise
//! level estimated from the matches themselves.
//!
//! Both errors are Sampson errors, first-order geometric distances in the 4-D space of a
//! match, so with image noise of σ px they are σ² χ² with 2 degrees of freedom per match
//! for the homography (a point) and 1 for the fundamental matrix (a line). Under the
//! hypothesis "coplanar", both models hold and
//!
//! T = [(RSS_H − RSS_F) / (n − 1)] / [RSS_F / (n − 8)]
//!
//! follows Fisher's F(n − 1, n − 8) (RSS_H has 2n − 8 degrees of freedom, RSS_F n − 7, of
//! which one more is absorbed by the freedom F keeps on planar points): the target is
//! called coplanar unless T exceeds the 1 − α quantile. σ̂, the noise the data show, is
//! √(RSS_H / (2n − 8)) for a coplanar target and √(RSS_F / (n − 7)) otherwise.
//!
//! With fewer matches the noise cannot be told from the data, and the test takes a noise
//! level σ instead (the caller's, or [`DEFAULT_NOISE_PX`]): under "coplanar" RSS_H / σ²
//! follows χ²(2n − 8), and the target is coplanar unless it exceeds the 1 − α quantile
//! ([`plane_evidence_with_noise`], from 5 matches on).
//!
//! With K the epipolar model is the calibrated one, E with 5 degrees of freedom, which
//! planar points determine too: T = [(RSS_H − RSS_E)/(n − 3)] / [RSS_E/(n − 5)] follows
//! F(n − 3, n − 5) ([`plane_evidence_calibrated`]).

use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor};

use crate::geometry::estimation::epipolar::{
    fit_fundamental, fundamental_linear, sampson_distance,
};
use crate::geometry::estimation::five_point::{calibrated_fundamental, refine_calibrated};
use crate::geometry::estimation::homography::homography_sampson_squared;
use crate::geometry::estimation::linear::{Point, DEGENERATE};
use crate::geometry::linalg::Mat3;

/// The test's level: a coplanar target is called non-coplanar in 1 of 1,000 noisy draws.
pub const SIGNIFICANCE: f64 = 0.001;
/// Matches from which the paired test decides (with K): enough for its signed-rank sum
/// to be normal.
pub const PAIRED_MIN_POINTS: usize = 40;
/// The paired test's critical value for its z: 6, a level of 1e-9. The signs it counts
/// are fair coins for isotropic noise; a detector's localization on a foreshortened
/// texture is not quite isotropic, and real planes gave z up to 4 (bench/sift.py), where
/// a second face or parallax gives 7–26.
const PAIRED_CRITICAL: f64 = 6.0;
/// Matches the test needs (n − 8 ≥ 2 degrees of freedom for the noise).
pub const MIN_POINTS: usize = 10;
/// An RMS Sampson error of the homography below this is an exact fit, whatever F does.
const EXACT_PX: f64 = 1e-6;
/// The noise the χ² test assumes when the caller gives none (px, each image coordinate):
/// a tracker's corners are better, a detector's keypoints of large scale worse.
pub const DEFAULT_NOISE_PX: f64 = 1.0;
/// The χ² test's level: with a few matches, the homography's squared Sampson errors are a
/// little heavier-tailed than their first-order χ² (the 99th percentile of RSS_H / σ² at
/// 6 matches: 14.3 against χ²(4)'s 13.3), and a planar target must not be called
/// otherwise for its noise.
pub const SIGNIFICANCE_WITH_NOISE: f64 = 1e-4;
/// Matches the χ² test needs (2n − 8 ≥ 2 degrees of freedom).
pub const MIN_POINTS_WITH_NOISE: usize = 5;

/// Which test decided, and where its noise level came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaneTest {
    /// Fisher's F of H against F, the noise estimated from the matches (≥ 10 of them).
    Fisher,
    /// The same against the calibrated F of K (E: 5 degrees of freedom).
    FisherCalibrated,
    /// With K, from [`PAIRED_MIN_POINTS`] matches: the paired test of H against the
    /// calibrated F, which lets the noise differ from match to match and have heavy
    /// tails. (Not without K: an uncalibrated F on a plane's matches is free to turn its
    /// epipolar lines along the errors' longer axis, and the signs are not fair coins.)
    PairedCalibrated,
    /// χ² of H's errors at the caller's noise level.
    ChiSquareGiven,
    /// χ² of H's errors at [`DEFAULT_NOISE_PX`].
    ChiSquareDefault,
}

/// What the data say about the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneEvidence {
    /// The noise (px): σ̂ the matches show ([`PlaneTest::Fisher`]), or σ the χ² test
    /// assumed.
    pub noise_px: f64,
    /// RMS Sampson error of the homography and of the fundamental matrix (px); when the
    /// homography fits to 1e-6 px F is not fitted and its RMS is the homography's.
    pub homography_rms_px: f64,
    /// `None` when the test fitted no F (the χ² test).
    pub fundamental_rms_px: Option<f64>,
    /// T and its critical value at [`SIGNIFICANCE`].
    pub statistic: f64,
    pub critical: f64,
    pub coplanar: bool,
    /// The F fitted for the test and its 8-point conditioning ([`fit_fundamental`]), for
    /// the epipole to reuse; `None` on an exact fit of the homography.
    pub fundamental: Option<(Mat3, f64)>,
    pub test: PlaneTest,
}

/// RSS_H, the sum of the homography's squared Sampson errors, and their RMS; `None` when
/// not finite.
fn homography_errors(h: &Mat3, desired: &[Point], initial: &[Point]) -> Option<(f64, f64)> {
    let rss: f64 = desired
        .iter()
        .zip(initial)
        .map(|(d, i)| homography_sampson_squared(h, d, i))
        .sum();
    let rms = (rss / desired.len() as f64).sqrt();
    rms.is_finite().then_some((rss, rms))
}

/// The test on the matches `desired[i] ↔ initial[i]` with the homography `h` fitted to all
/// of them; `None` with fewer than [`MIN_POINTS`] matches or no fundamental matrix at all.
pub fn plane_evidence(h: &Mat3, desired: &[Point], initial: &[Point]) -> Option<PlaneEvidence> {
    let fit = || fit_fundamental(desired, initial).ok();
    fisher(h, desired, initial, fit, [1.0, 8.0, 7.0], PlaneTest::Fisher)
}

/// The test with K (≥ [`MIN_POINTS`] matches): H against the calibrated F of
/// [`calibrated_fundamental`] (5 degrees of freedom, determined by planar points too), so
/// T = [(RSS_H − RSS_E)/(n − 3)] / [RSS_E/(n − 5)] against F(n − 3, n − 5): three more
/// degrees of freedom for the noise than F's test, where 10–15 matches have few. `robust`:
/// the robust loop's calibrated F, if it fitted one (the one it narrowed these matches
/// to, or where it took the plane's mask, the one it tried the matches off the plane
/// with), refined without new fives ([`refine_calibrated`]); the fives where that fails.
/// `None` where no essential matrix fits.
pub fn plane_evidence_calibrated(
    h: &Mat3,
    desired: &[Point],
    initial: &[Point],
    (k, k_inv): (&Mat3, &Mat3),
    robust: Option<&Mat3>,
) -> Option<PlaneEvidence> {
    let fit = || {
        // The robust loop's calibrated F, refined here; else the 8-point F as one start
        // (none where planar points leave it undetermined): linear, as the refinement of
        // E from it does what refining it first would.
        if let Some(f) = robust.and_then(|f| refine_calibrated(f, desired, initial, k, k_inv).ok())
        {
            return Some((f, 1.0));
        }
        let start = fundamental_linear(desired, initial)
            .ok()
            .filter(|(_, c)| *c >= DEGENERATE)
            .map(|(f, _)| f);
        let (f, _) = calibrated_fundamental(desired, initial, k, k_inv, start.as_ref()).ok()?;
        Some((f, 1.0))
    };
    let test = if desired.len() >= PAIRED_MIN_POINTS {
        PlaneTest::PairedCalibrated
    } else {
        PlaneTest::FisherCalibrated
    };
    fisher(h, desired, initial, fit, [3.0, 5.0, 5.0], test)
}

/// Fisher's test of H against the epipolar model `fit` gives (F or E, with its 8-point
/// conditioning): T = [(RSS_H − RSS_F)/(n − a)] / [RSS_F/(n − b)] against F(n − a, n − b),
/// and σ̂ from the model chosen, H's 2n − 8 degrees of freedom or the epipolar n − c;
/// `[a, b, c]` = `dof`.
fn fisher(
    h: &Mat3,
    desired: &[Point],
    initial: &[Point],
    fit: impl FnOnce() -> Option<(Mat3, f64)>,
    [a, b, c]: [f64; 3],
    test: PlaneTest,
) -> Option<PlaneEvidence> {
    let n = desired.len();
    if n < MIN_POINTS {
        return None;
    }
    let nf = n as f64;
    let (rss_h, homography_rms_px) = homography_errors(h, desired, initial)?;
    // An exact fit needs no F (and a coplanar F is not determined): F fits at least as
    // well as H, so H's error stands for both.
    let fundamental = if homography_rms_px <= EXACT_PX {
        None
    } else {
        Some(fit()?)
    };
    let r2_f: Vec<f64> = match fundamental {
        None => Vec::new(),
        Some((f, _)) => desired
            .iter()
            .zip(initial)
            .map(|(d, i)| sampson_distance(&f, d, i).powi(2))
            .collect(),
    };
    let rss_f = if r2_f.is_empty() {
        rss_h
    } else {
        r2_f.iter().sum::<f64>().min(rss_h)
    };
    if !rss_f.is_finite() {
        return None;
    }
    let paired = test == PlaneTest::PairedCalibrated;
    let critical = if paired {
        PAIRED_CRITICAL
    } else {
        FisherSnedecor::new(nf - a, nf - b)
            .ok()?
            .inverse_cdf(1.0 - SIGNIFICANCE)
    };
    // F fitting exactly while H does not is parallax without noise: T is as large as a
    // number gets (answers carry no infinity).
    let statistic = if homography_rms_px <= EXACT_PX {
        0.0
    } else if paired {
        let r2_h = desired
            .iter()
            .zip(initial)
            .map(|(d, i)| homography_sampson_squared(h, d, i));
        paired_statistic(r2_h, &r2_f, (2.0 * nf - 8.0) / (nf - c))
    } else {
        (((rss_h - rss_f) / (nf - a)) / (rss_f / (nf - b))).min(f64::MAX)
    };
    Some(PlaneEvidence {
        noise_px: if statistic <= critical {
            (rss_h / (2.0 * nf - 8.0)).sqrt()
        } else {
            (rss_f / (nf - c)).sqrt()
        },
        homography_rms_px,
        fundamental_rms_px: Some((rss_f / nf).sqrt()),
        statistic,
        critical,
        coplanar: statistic <= critical,
        fundamental,
        test,
    })
}

/// The paired test's statistic (docs/MATH.md, "Plane or not"): under "coplanar" each
/// match's dᵢ = r²_H,ᵢ − w r²_F,ᵢ (w the ratio of the two models' degrees of freedom) is
/// the difference of the squares of its error across and along its epipolar line, which
/// is symmetric about 0 whatever the match's own noise and however heavy its tails. So
/// the signs of the dᵢ are fair coins, and Wilcoxon's signed-rank statistic, as a
/// standard normal z, tests them: parallax makes the large dᵢ positive, and z large.
fn paired_statistic(r2_h: impl Iterator<Item = f64>, r2_f: &[f64], w: f64) -> f64 {
    let mut d: Vec<f64> = r2_h
        .zip(r2_f)
        .map(|(h, f)| h - w * f)
        .filter(|v| *v != 0.0 && !v.is_nan())
        .collect();
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let n = d.len() as f64;
    let signed: f64 = d
        .iter()
        .enumerate()
        .map(|(rank, v)| (rank as f64 + 1.0) * v.signum())
        .sum();
    let z = signed / (n * (n + 1.0) * (2.0 * n + 1.0) / 6.0).sqrt();
    if z.is_finite() {
        z
    } else {
        0.0
    }
}

/// The test at a known noise level `sigma_px` (`given` by the caller, else the default):
/// RSS_H / σ² against χ²(2n − 8) at [`SIGNIFICANCE_WITH_NOISE`]; `None` with fewer than
/// [`MIN_POINTS_WITH_NOISE`] matches or a σ that is no positive number.
pub fn plane_evidence_with_noise(
    h: &Mat3,
    desired: &[Point],
    initial: &[Point],
    sigma_px: f64,
    given: bool,
) -> Option<PlaneEvidence> {
    let n = desired.len();
    if n < MIN_POINTS_WITH_NOISE || !(sigma_px.is_finite() && sigma_px > 0.0) {
        return None;
    }
    let (rss_h, homography_rms_px) = homography_errors(h, desired, initial)?;
    let statistic = (rss_h / (sigma_px * sigma_px)).min(f64::MAX);
    let critical = ChiSquared::new(2.0 * n as f64 - 8.0)
        .ok()?
        .inverse_cdf(1.0 - SIGNIFICANCE_WITH_NOISE);
    Some(PlaneEvidence {
        noise_px: sigma_px,
        homography_rms_px,
        fundamental_rms_px: None,
        statistic,
        critical,
        coplanar: statistic <= critical,
        fundamental: None,
        test: if given {
            PlaneTest::ChiSquareGiven
        } else {
            PlaneTest::ChiSquareDefault
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chi_square_test_takes_the_noise_it_is_given() {
        // Five matches of the identity, the last 3.5 px off: a squared Sampson error of
        // 6.1 px² (the 3.5 px shared by both images), within χ²(2)'s 99.99 % quantile of
        // 18.4 at σ = 1 px (6.1), not at σ = 0.5 px (24.5).
        let desired: Vec<Point> = [
            (0.0, 0.0),
            (100.0, 0.0),
            (0.0, 100.0),
            (100.0, 100.0),
            (50.0, 40.0),
        ]
        .iter()
        .map(|&(x, y)| Point::new(x, y))
        .collect();
        let mut initial = desired.clone();
        initial[4].x += 3.5;
        let h = Mat3::identity();
        let at = |sigma| plane_evidence_with_noise(&h, &desired, &initial, sigma, true).unwrap();
        let (loose, tight) = (at(1.0), at(0.5));
        assert!(
            (loose.critical - 18.420_680_743_952_367).abs() < 1e-6,
            "{}",
            loose.critical
        );
        assert!(loose.coplanar && !tight.coplanar, "{loose:?} {tight:?}");
        assert_eq!(loose.test, PlaneTest::ChiSquareGiven);
        assert!(plane_evidence_with_noise(&h, &desired[..4], &initial[..4], 1.0, false).is_none());
    }
}

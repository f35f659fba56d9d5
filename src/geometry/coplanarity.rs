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

use statrs::distribution::{ContinuousCDF, FisherSnedecor};

use super::estimation::{fit_fundamental, homography_sampson_squared, sampson_distance, Point};
use super::Mat3;

/// The test's level: a coplanar target is called non-coplanar in 1 of 1,000 noisy draws.
pub const SIGNIFICANCE: f64 = 0.001;
/// Matches the test needs (n − 8 ≥ 2 degrees of freedom for the noise).
pub const MIN_POINTS: usize = 10;
/// An RMS Sampson error of the homography below this is an exact fit, whatever F does.
const EXACT_PX: f64 = 1e-6;

/// What the data say about the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneEvidence {
    /// σ̂, the noise the matches show (px).
    pub noise_px: f64,
    /// RMS Sampson error of the homography and of the fundamental matrix (px); when the
    /// homography fits to 1e-6 px F is not fitted and its RMS is the homography's.
    pub homography_rms_px: f64,
    pub fundamental_rms_px: f64,
    /// T and its critical value at [`SIGNIFICANCE`].
    pub statistic: f64,
    pub critical: f64,
    pub coplanar: bool,
    /// The F fitted for the test and its 8-point conditioning ([`fit_fundamental`]), for
    /// the epipole to reuse; `None` on an exact fit of the homography.
    pub fundamental: Option<(Mat3, f64)>,
}

/// The test on the matches `desired[i] ↔ initial[i]` with the homography `h` fitted to all
/// of them; `None` with fewer than [`MIN_POINTS`] matches or no fundamental matrix at all.
pub fn plane_evidence(h: &Mat3, desired: &[Point], initial: &[Point]) -> Option<PlaneEvidence> {
    let n = desired.len();
    if n < MIN_POINTS {
        return None;
    }
    let nf = n as f64;
    let rss_h: f64 = desired
        .iter()
        .zip(initial)
        .map(|(d, i)| homography_sampson_squared(h, d, i))
        .sum();
    let homography_rms_px = (rss_h / nf).sqrt();
    if !homography_rms_px.is_finite() {
        return None;
    }
    // An exact fit needs no F (and a coplanar F is not determined): F fits at least as
    // well as H, so H's error stands for both.
    let fundamental = if homography_rms_px <= EXACT_PX {
        None
    } else {
        Some(fit_fundamental(desired, initial).ok()?)
    };
    let rss_f = match fundamental {
        None => rss_h,
        Some((f, _)) => desired
            .iter()
            .zip(initial)
            .map(|(d, i)| sampson_distance(&f, d, i).powi(2))
            .sum::<f64>()
            .min(rss_h),
    };
    if !rss_f.is_finite() {
        return None;
    }
    // F fitting exactly while H does not is parallax without noise: T is as large as a
    // number gets (answers carry no infinity).
    let statistic = if homography_rms_px <= EXACT_PX {
        0.0
    } else {
        (((rss_h - rss_f) / (nf - 1.0)) / (rss_f / (nf - 8.0))).min(f64::MAX)
    };
    let critical = FisherSnedecor::new(nf - 1.0, nf - 8.0)
        .ok()?
        .inverse_cdf(1.0 - SIGNIFICANCE);
    Some(PlaneEvidence {
        // σ̂ from the model chosen: H's 2n − 8 degrees of freedom, or F's n − 7.
        noise_px: if statistic <= critical {
            (rss_h / (2.0 * nf - 8.0)).sqrt()
        } else {
            (rss_f / (nf - 7.0)).sqrt()
        },
        homography_rms_px,
        fundamental_rms_px: (rss_f / nf).sqrt(),
        statistic,
        critical,
        coplanar: statistic <= critical,
        fundamental,
    })
}

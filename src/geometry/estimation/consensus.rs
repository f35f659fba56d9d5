//! Random-sample consensus (docs/MATH.md, "Outliers"): the seeded sampler, least
//! quantile of squares, and MSAC with its adaptive stop. Generic over the model: the
//! callers give the minimal fit and the residual. Also the matches a sample or a mask
//! picks.

use std::borrow::Cow;

use super::linear::Point;
use crate::geometry::deadline::Deadline;

/// A small deterministic generator for sampling (SplitMix64).
#[derive(Debug, Clone)]
pub struct SampleRng(u64);

impl SampleRng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// `k` distinct indices below `n`.
    pub fn sample(&mut self, n: usize, k: usize, out: &mut Vec<usize>) {
        out.clear();
        while out.len() < k {
            let i = (self.next() % n as u64) as usize;
            if !out.contains(&i) {
                out.push(i);
            }
        }
    }
}

/// Limits of the robust search.
pub const RANSAC_MAX_ITERATIONS: usize = 2000;

/// The robust loops look at the clock every this many samples (each costs O(n)).
const DEADLINE_EVERY: usize = 8;

const RANSAC_CONFIDENCE: f64 = 0.999;

/// Least quantile of squares (Rousseeuw's least median, at any `quantile`): over
/// `iterations` random minimal samples, the model whose `quantile` of squared residuals
/// over the matches outside its sample (which it fits exactly) is smallest; returns that
/// quantile and its model. It needs no threshold, so it gives the noise scale MSAC's
/// threshold comes from. No adaptive stop: its own scale would always call the quantile
/// inliers, so the count is the caller's ([`lqs_iterations`]). Deterministic; `None`
/// when no sample gave a model. Stops early at `deadline`, whose caller then gives up.
#[allow(clippy::too_many_arguments)]
pub fn lqs<M>(
    n: usize,
    sample_size: usize,
    iterations: usize,
    quantile: f64,
    fit: impl Fn(&[usize]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    deadline: Deadline,
) -> Option<(f64, M)> {
    if n <= sample_size {
        return None;
    }
    let mut rng = SampleRng::new(0x5EED_1A3D_5000_0001 ^ n as u64);
    let mut best: Option<(f64, M)> = None;
    let (mut sample, mut squares) = (Vec::with_capacity(sample_size), Vec::with_capacity(n));
    for k in 0..iterations.min(RANSAC_MAX_ITERATIONS) {
        if k % DEADLINE_EVERY == 0 && deadline.passed() {
            break;
        }
        rng.sample(n, sample_size, &mut sample);
        let Some(model) = fit(&sample) else { continue };
        // Over the matches outside the sample, which the model fits exactly: with 16
        // matches and 8-point samples the quantile would otherwise be the sample's.
        squares.clear();
        squares.extend((0..n).filter(|j| !sample.contains(j)).map(|j| {
            let r = residual(&model, j);
            if r.is_finite() {
                r * r
            } else {
                f64::INFINITY
            }
        }));
        let at = ((squares.len() as f64 * quantile) as usize).min(squares.len() - 1);
        let median = *squares.select_nth_unstable_by(at, f64::total_cmp).1;
        if best.as_ref().is_none_or(|(b, _)| median < *b) {
            best = Some((median, model));
        }
    }
    best
}

/// Samples for one all-inlier minimal sample at `confidence` when a share `inliers` of
/// the matches are inliers: 72 of 4 points, 1,177 of 8 at 99 % when half are.
pub fn lqs_iterations(sample_size: usize, confidence: f64, inliers: f64) -> usize {
    let p_good = inliers.powi(sample_size as i32);
    ((1.0 - confidence).ln() / (1.0 - p_good).ln()).ceil() as usize
}

/// MSAC: fit a model to random minimal samples, score Σ min(r², τ²), keep the best.
/// Deterministic for a given input (fixed seed). Returns the inlier mask of the best
/// model (r ≤ τ), or `None` when no sample gave a model. Stops early at `deadline`,
/// whose caller then gives up.
pub fn msac<M>(
    n: usize,
    sample_size: usize,
    max_iterations: usize,
    threshold: f64,
    fit: impl Fn(&[usize]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    deadline: Deadline,
) -> Option<Vec<bool>> {
    if n < sample_size {
        return None;
    }
    let mut rng = SampleRng::new(0x5EED_5E70_0A7B_0001 ^ n as u64);
    let t2 = threshold * threshold;
    let squared = |model: &M, j: usize| {
        let r = residual(model, j);
        if r.is_finite() {
            r * r
        } else {
            f64::INFINITY
        }
    };
    let mut best: Option<(f64, M)> = None;
    let mut sample = Vec::with_capacity(sample_size);
    let mut limit = max_iterations.min(RANSAC_MAX_ITERATIONS);
    let mut i = 0;
    'samples: while i < limit {
        if i % DEADLINE_EVERY == 0 && deadline.passed() {
            break;
        }
        i += 1;
        rng.sample(n, sample_size, &mut sample);
        let Some(model) = fit(&sample) else { continue };
        // The score only grows: once it reaches the best's, this model cannot win
        // (the same choice as the whole sum, at a fraction of the residuals).
        let bound = best.as_ref().map_or(f64::INFINITY, |(s, _)| *s);
        let (mut score, mut inliers) = (0.0, 0usize);
        for j in 0..n {
            let r2 = squared(&model, j);
            score += r2.min(t2);
            inliers += usize::from(r2 <= t2);
            if score >= bound {
                continue 'samples;
            }
        }
        let p_good = (inliers as f64 / n as f64).powi(sample_size as i32);
        if p_good >= 1.0 {
            limit = i;
        } else if p_good > 0.0 {
            let needed = ((1.0 - RANSAC_CONFIDENCE).ln() / (1.0 - p_good).ln()).ceil();
            if needed.is_finite() {
                limit = limit.min((needed as usize).max(i));
            }
        }
        best = Some((score, model));
    }
    let (_, model) = best?;
    Some((0..n).map(|j| squared(&model, j) <= t2).collect())
}

/// At most `most` of the indices 0..n, spread evenly (every ⌊k n / m⌋-th): the pools the
/// estimators fit and score on where a detector's thousands would cost too much.
pub fn spread(n: usize, most: usize) -> Vec<usize> {
    let m = n.min(most);
    (0..m).map(|k| k * n / m).collect()
}

/// The points `mask` keeps: `points` itself when it keeps all (the usual case, without
/// `robust`), else a copy of those kept.
pub fn kept<'a>(points: &'a [Point], mask: &[bool]) -> Cow<'a, [Point]> {
    let count = mask.iter().filter(|&&m| m).count();
    if count == points.len() {
        return Cow::Borrowed(points);
    }
    let mut out = Vec::with_capacity(count);
    out.extend(points.iter().zip(mask).filter(|(_, &m)| m).map(|(p, _)| *p));
    Cow::Owned(out)
}

/// The matches of the sample `s`, desired and initial.
pub fn subset(desired: &[Point], initial: &[Point], s: &[usize]) -> (Vec<Point>, Vec<Point>) {
    s.iter().map(|&j| (desired[j], initial[j])).unzip()
}

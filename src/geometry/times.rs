//! The times a plan is sampled at, and the optimal timing law q(t) of the paper.

use crate::geometry::error::{GeometryError, Result};

/// The optimal timing law of the paper, q(t) = 3t² − 2t³ (eq. (15) and its proof).
#[inline]
pub fn timing_q(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// dq/dt = 6t(1 − t).
#[inline]
pub fn timing_q_dot(t: f64) -> f64 {
    6.0 * t * (1.0 - t)
}

/// Validated sample times, each in [0, 1]: N evenly spaced, or a caller's list.
///
/// Evenly spaced times are computed when read ([`Times::iter`]), not stored: a request
/// for `samples` allocates nothing for its times.
#[derive(Debug, Clone, PartialEq)]
pub struct Times(Spacing);

#[derive(Debug, Clone, PartialEq)]
enum Spacing {
    /// `0`, `1 / (n − 1)`, …, `1`, for n ≥ 2.
    Even(usize),
    List(Vec<f64>),
}

impl Times {
    /// N ≥ 2 evenly spaced times on [0, 1], both ends included.
    pub fn evenly(samples: usize) -> Result<Self> {
        if samples < 2 {
            return Err(GeometryError::invalid(
                "samples",
                "must be at least 2 (both ends of [0, 1] are included)",
            ));
        }
        Ok(Self(Spacing::Even(samples)))
    }

    /// Explicit times, each finite and in [0, 1].
    pub fn from_list(times: Vec<f64>) -> Result<Self> {
        if times.is_empty() {
            return Err(GeometryError::invalid(
                "times",
                "must hold at least one time",
            ));
        }
        if let Some((i, t)) = times
            .iter()
            .enumerate()
            .find(|(_, t)| !(0.0..=1.0).contains(*t))
        {
            return Err(GeometryError::invalid(
                format!("times[{i}]"),
                format!("{t:?} is outside [0, 1]"),
            ));
        }
        Ok(Self(Spacing::List(times)))
    }

    /// The times, in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f64> + Clone + '_ {
        (0..self.len()).map(move |i| self.at(i))
    }

    /// The `i`-th time (`i < len()`; past the end, 1).
    pub fn at(&self, i: usize) -> f64 {
        match &self.0 {
            Spacing::Even(n) => i as f64 / (n - 1) as f64,
            Spacing::List(times) => times.get(i).copied().unwrap_or(1.0),
        }
    }

    pub fn len(&self) -> usize {
        match &self.0 {
            Spacing::Even(n) => *n,
            Spacing::List(times) => times.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

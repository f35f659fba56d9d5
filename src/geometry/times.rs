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

/// Samples when a request gives no timing.
pub const DEFAULT_SAMPLES: u64 = 11;

/// The timing fields of a request: `samples`, `times` (unit t) or `times_s` (seconds of a
/// motion of `duration_s`), one of them; none is [`DEFAULT_SAMPLES`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timing {
    pub samples: Option<u64>,
    pub times: Option<Vec<f64>>,
    pub times_s: Option<Vec<f64>>,
    pub duration_s: Option<f64>,
}

impl Timing {
    /// How many samples it asks for, before validation (what admission weighs).
    pub fn count(&self) -> usize {
        self.times.as_ref().or(self.times_s.as_ref()).map_or_else(
            || usize::try_from(self.samples.unwrap_or(DEFAULT_SAMPLES)).unwrap_or(usize::MAX),
            Vec::len,
        )
    }

    /// The validated times, within `max_samples`, and the motion's duration when given.
    pub fn resolve(self, max_samples: usize) -> Result<(Times, Option<f64>)> {
        let given = [
            ("samples", self.samples.is_some()),
            ("times", self.times.is_some()),
            ("times_s", self.times_s.is_some()),
        ];
        let mut named = given
            .iter()
            .filter(|(_, given)| *given)
            .map(|(name, _)| *name);
        if let (Some(first), Some(second)) = (named.next(), named.next()) {
            return Err(GeometryError::invalid(
                second,
                format!("give one of `samples`, `times` and `times_s`: `{first}` is given too"),
            ));
        }
        let too_many = |field: &str| {
            GeometryError::invalid(field, format!("at most {max_samples} times per request"))
        };
        let times = if let Some(times) = self.times {
            if times.len() > max_samples {
                return Err(too_many("times"));
            }
            Times::from_list(times)?
        } else if let Some(seconds) = self.times_s {
            if seconds.len() > max_samples {
                return Err(too_many("times_s"));
            }
            let duration = check_duration(self.duration_s)?.ok_or_else(|| {
                GeometryError::invalid(
                    "times_s",
                    "times in seconds need `duration_s`, the whole motion's",
                )
            })?;
            Times::from_seconds(&seconds, duration)?
        } else {
            let n = self.samples.unwrap_or(DEFAULT_SAMPLES);
            if n > max_samples as u64 {
                return Err(GeometryError::invalid(
                    "samples",
                    format!("at most {max_samples} samples per request, got {n}"),
                ));
            }
            Times::evenly(n as usize)?
        };
        Ok((times, check_duration(self.duration_s)?))
    }
}

impl Times {
    /// Times given in seconds of a motion of `duration` s, as unit t (`times_s[i]` names
    /// the one outside [0, duration]).
    pub fn from_seconds(seconds: &[f64], duration: f64) -> Result<Self> {
        if let Some((i, s)) = seconds
            .iter()
            .enumerate()
            .find(|(_, s)| !(0.0..=duration).contains(*s))
        {
            return Err(GeometryError::invalid(
                format!("times_s[{i}]"),
                format!("{s:?} is outside [0, duration_s] = [0, {duration:?}]"),
            ));
        }
        // The last second is the end exactly, whatever the division rounds to.
        let times = seconds
            .iter()
            .map(|s| {
                if *s == duration {
                    1.0
                } else {
                    (s / duration).min(1.0)
                }
            })
            .collect();
        Self::from_list(times)
    }
}

/// Validate a duration (s).
pub fn check_duration(d: Option<f64>) -> Result<Option<f64>> {
    match d {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            Err(GeometryError::invalid("duration_s", "must be a number > 0"))
        }
        other => Ok(other),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timed(samples: Option<u64>, times: Option<&[f64]>, times_s: Option<&[f64]>) -> Timing {
        Timing {
            samples,
            times: times.map(<[f64]>::to_vec),
            times_s: times_s.map(<[f64]>::to_vec),
            duration_s: Some(10.0),
        }
    }

    #[test]
    fn the_work_of_a_request_counts_its_times_else_its_samples() {
        assert_eq!(timed(None, Some(&[0.0; 600]), None).count(), 600);
        assert_eq!(timed(None, None, Some(&[0.0; 30])).count(), 30);
        assert_eq!(
            timed(Some(7), Some(&[0.5]), None).count(),
            1,
            "times decide"
        );
        assert_eq!(timed(Some(7), None, None).count(), 7);
        assert_eq!(timed(None, None, None).count(), DEFAULT_SAMPLES as usize);
    }

    #[test]
    fn times_in_seconds_are_scaled_by_the_duration() {
        let (times, _) = timed(None, None, Some(&[0.0, 5.0, 10.0]))
            .resolve(100)
            .unwrap();
        assert_eq!(times.iter().collect::<Vec<_>>(), [0.0, 0.5, 1.0]);
        let e = timed(None, None, Some(&[10.5])).resolve(100).unwrap_err();
        assert_eq!(e.field(), "times_s[0]");
        let e = timed(Some(3), None, Some(&[1.0])).resolve(100).unwrap_err();
        assert_eq!(e.field(), "times_s");
        let mut no_duration = timed(None, None, Some(&[1.0]));
        no_duration.duration_s = None;
        let e = no_duration.resolve(100).unwrap_err();
        assert_eq!(e.field(), "times_s");
    }
}

//! The shortest duration under speed limits (docs/MATH.md, "Speed limits"). Every rate of
//! a path scales with 1/T for a duration T, so T is exact once the largest of each speed
//! over t in [0, 1] is known: T = max over the limits of peak / limit.

use crate::geometry::bounds::finite_or;
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};

/// The limits a caller may set (any subset), per second.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpeedLimits {
    /// Pixels per second, of every point.
    pub pixel: Option<f64>,
    /// Radians per second, of the camera's angular velocity.
    pub rotation: Option<f64>,
    /// Units of d* per second, of the camera's translation b/d*.
    pub translation: Option<f64>,
}

/// Which limit sets the duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    Pixel,
    Rotation,
    Translation,
}

/// The speeds of a path at one t, per unit t: the fastest point's image speed (when there
/// are points) and the camera's angular and translational speeds (when there is a pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speeds {
    pub pixel: Option<f64>,
    pub rotation: Option<f64>,
    pub translation: Option<f64>,
}

/// The chosen duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed {
    pub duration_s: f64,
    pub binding: Binding,
    /// Where the binding speed peaks (unit t).
    pub at_t: f64,
}

/// Evaluations of the dense pass before the peaks are refined.
const DENSE: usize = 2048;

impl SpeedLimits {
    pub fn is_empty(&self) -> bool {
        self.pixel.is_none() && self.rotation.is_none() && self.translation.is_none()
    }

    fn check(&self) -> Result<()> {
        for (v, field) in [
            (self.pixel, "limits.max_pixel_speed"),
            (self.rotation, "limits.max_rotation_speed"),
            (self.translation, "limits.max_translation_speed"),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(GeometryError::invalid(field, "must be a number > 0"));
                }
            }
        }
        if self.is_empty() {
            return Err(GeometryError::invalid(
                "limits",
                "give at least one of max_pixel_speed, max_rotation_speed, max_translation_speed",
            ));
        }
        Ok(())
    }
}

/// The largest value of `f` over [0, 1] and where: a dense pass, then golden-section
/// refinement of the three largest local maxima to 1e-12 in t.
/// Gives up at `deadline`.
fn peak(mut f: impl FnMut(f64) -> f64, deadline: Deadline) -> Result<(f64, f64)> {
    let mut values = Vec::with_capacity(DENSE + 1);
    for k in 0..=DENSE {
        if k % 64 == 0 {
            deadline.check()?;
        }
        values.push(f(k as f64 / DENSE as f64));
    }
    let mut candidates: Vec<usize> = (0..=DENSE)
        .filter(|&k| {
            let left = if k == 0 {
                f64::NEG_INFINITY
            } else {
                values[k - 1]
            };
            let right = if k == DENSE {
                f64::NEG_INFINITY
            } else {
                values[k + 1]
            };
            values[k] >= left && values[k] >= right
        })
        .collect();
    candidates.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    let mut best = (f64::NEG_INFINITY, 0.0);
    for &k in candidates.iter().take(3) {
        deadline.check()?;
        let h = 1.0 / DENSE as f64;
        let (mut a, mut b) = ((k as f64 - 1.0) * h, (k as f64 + 1.0) * h);
        (a, b) = (a.max(0.0), b.min(1.0));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
        let (mut fc, mut fd) = (f(c), f(d));
        while b - a > 1e-12 {
            if fc > fd {
                (b, d, fd) = (d, c, fc);
                c = b - g * (b - a);
                fc = f(c);
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + g * (b - a);
                fd = f(d);
            }
        }
        for (t, v) in [(k as f64 * h, values[k]), (c, fc), (d, fd)] {
            if v > best.0 {
                best = (v, t);
            }
        }
    }
    Ok(best)
}

/// The shortest duration that keeps each limited speed within its limit for every t.
/// `speeds(t)` gives the path's speeds per unit t; a limit on a speed the path does not
/// have (no points, no pose) is refused naming it. Gives up at `deadline`.
pub fn shortest_duration(
    limits: &SpeedLimits,
    deadline: Deadline,
    mut speeds: impl FnMut(f64) -> Speeds,
) -> Result<Timed> {
    limits.check()?;
    let probe = speeds(0.5);
    let wanted = [
        (
            limits.pixel,
            probe.pixel.is_some(),
            Binding::Pixel,
            "limits.max_pixel_speed",
            "needs points: it is a limit of /feature-trajectories",
        ),
        (
            limits.rotation,
            probe.rotation.is_some(),
            Binding::Rotation,
            "limits.max_rotation_speed",
            "needs the camera pose of a decomposition: give k",
        ),
        (
            limits.translation,
            probe.translation.is_some(),
            Binding::Translation,
            "limits.max_translation_speed",
            "needs the camera pose of a decomposition: give k",
        ),
    ];
    let mut best: Option<Timed> = None;
    for (limit, available, binding, field, why) in wanted {
        let Some(limit) = limit else { continue };
        if !available {
            return Err(GeometryError::invalid(field, why));
        }
        let (top, at_t) = peak(
            &mut |t| {
                let s = speeds(t);
                match binding {
                    Binding::Pixel => s.pixel,
                    Binding::Rotation => s.rotation,
                    Binding::Translation => s.translation,
                }
                .unwrap_or(0.0)
            },
            deadline,
        )?;
        if !top.is_finite() {
            return Err(GeometryError::degenerate(
                field,
                "the path's speed is not finite somewhere in [0, 1]",
            ));
        }
        let duration_s = top / limit;
        if best.is_none_or(|b| duration_s > b.duration_s) {
            best = Some(Timed {
                duration_s,
                binding,
                at_t,
            });
        }
    }
    match best {
        Some(t) if t.duration_s > 0.0 => Ok(t),
        _ if moves(&probe) => Err(GeometryError::degenerate(
            "limits",
            "the limited speeds are zero for every t (the camera moves, but not in a way \
             they limit): the limits never bind, so no duration is the shortest (give \
             duration_s, or a limit on a speed this path has)",
        )),
        _ => Err(GeometryError::degenerate(
            "limits",
            "the path does not move: no duration is the shortest (give duration_s)",
        )),
    }
}

/// Whether any speed of `probe` (taken mid-path, where every optimal path is fastest) is
/// not zero.
fn moves(probe: &Speeds) -> bool {
    [probe.pixel, probe.rotation, probe.translation]
        .iter()
        .flatten()
        .any(|&v| v > 0.0)
}

/// With `limits`, the shortest duration under them ([`shortest_duration`]), refused
/// beside a given `duration` (the limits choose it); without, none.
pub fn timed(
    limits: Option<&SpeedLimits>,
    duration: Option<f64>,
    deadline: Deadline,
    speeds: impl FnMut(f64) -> Speeds,
) -> Result<Option<Timed>> {
    let Some(limits) = limits else {
        return Ok(None);
    };
    if duration.is_some() {
        return Err(GeometryError::invalid(
            "limits",
            "give either `limits` (the duration is then chosen) or `duration_s`, not both",
        ));
    }
    let timed = shortest_duration(limits, deadline, speeds)?;
    finite_or(timed.duration_s.is_finite(), "limits")?;
    Ok(Some(timed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_of_a_known_function_is_found_to_the_bit_of_its_value() {
        // q̇ = 6t(1 − t) peaks at t = 0.5 with 1.5; a narrow bump between two dense samples
        // is found too.
        let (v, t) = peak(|t| 6.0 * t * (1.0 - t), Deadline::NONE).unwrap();
        assert!((v - 1.5).abs() < 1e-15 && (t - 0.5).abs() < 1e-6, "{v} {t}");
        let c = 0.3 + 0.25 / DENSE as f64;
        let (v, t) = peak(
            |t| 1.0 + (-((t - c) * DENSE as f64 * 2.0).powi(2)).exp(),
            Deadline::NONE,
        )
        .unwrap();
        assert!((v - 2.0).abs() < 1e-9 && (t - c).abs() < 1e-6, "{v} {t}");
    }

    #[test]
    fn the_search_stops_at_its_deadline() {
        use std::time::{Duration, Instant};
        let started = Instant::now();
        let deadline = Deadline::at(started + Duration::from_millis(30));
        let limits = SpeedLimits {
            pixel: Some(100.0),
            rotation: None,
            translation: None,
        };
        // A slow path: 0.2 ms a speed, 2,048 speeds in the dense pass alone.
        let e = shortest_duration(&limits, deadline, |t| {
            std::thread::sleep(Duration::from_micros(200));
            Speeds {
                pixel: Some(1.0 + t),
                rotation: None,
                translation: None,
            }
        })
        .unwrap_err();
        assert_eq!(e, GeometryError::DeadlinePassed);
        assert!(
            started.elapsed() < Duration::from_millis(100),
            "{:?}",
            started.elapsed()
        );
    }

    #[test]
    fn the_binding_limit_is_the_one_that_needs_the_longest_duration() {
        let speeds = |t: f64| Speeds {
            pixel: Some(1000.0 * 6.0 * t * (1.0 - t)),
            rotation: Some(6.0 * t * (1.0 - t)),
            translation: None,
        };
        let limits = SpeedLimits {
            pixel: Some(500.0),
            rotation: Some(0.5),
            translation: None,
        };
        let timed = shortest_duration(&limits, Deadline::NONE, speeds).unwrap();
        assert_eq!(timed.binding, Binding::Pixel);
        assert!((timed.duration_s - 3.0).abs() < 1e-12);
        let no_pose = SpeedLimits {
            translation: Some(1.0),
            ..limits
        };
        let err = shortest_duration(&no_pose, Deadline::NONE, speeds).unwrap_err();
        assert!(err.to_string().contains("max_translation_speed"), "{err}");
    }
}

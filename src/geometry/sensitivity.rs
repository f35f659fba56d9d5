//! How the plan depends on the calibration K̂ (docs/MATH.md item 6). Proposition 3 claims the
//! general path does not depend on K̂; that holds only under eqs. (3)–(5), which no
//! decomposition returns. This module measures instead of assuming: it plans with K̂
//! and with each reference calibration and compares the normalized G(t) and the image
//! trajectories of probe points.

use crate::geometry::bounds::{vector, Bounds};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::Point;
use crate::geometry::features::{self, FeatureInput, FeaturePlan, SampleBuffers};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::PointArray;
use crate::geometry::linalg::{relative_distance, Mat3, Vec3};
use crate::geometry::path::collineation::Motion;
use crate::geometry::path::collineation::{
    check_tolerance, CollineationPath, InitialCollineation, MotionRequest, SelectionHints,
    DEFAULT_TOLERANCE,
};
use crate::geometry::times::Times;
use crate::geometry::times::Timing;
use crate::geometry::warning::Warning;

/// What is compared.
#[derive(Debug, Clone)]
pub enum Probe<'a> {
    /// A collineation: trajectories of a 5 × 5 grid over [0, 2u0] × [0, 2v0] as points of Π.
    Collineation(Mat3),
    /// Matched points: their own planned trajectories.
    Points(Box<FeatureInput<'a>>),
}

/// What was compared: the caller's points, or the grid of points of Π.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Probed {
    Points,
    Grid,
}

/// One reference calibration and what it changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub k: Mat3,
    pub max_deviation_px: f64,
    pub max_deviation_g: f64,
    /// Sample time of the largest pixel deviation.
    pub at_t: f64,
    /// Why planning with this calibration failed, if it did.
    pub error: Option<String>,
}

/// One verified assumption.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub name: &'static str,
    pub ok: bool,
    pub detail: String,
}

/// The whole measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub motion: Motion,
    pub invariant: bool,
    pub max_deviation_px: f64,
    pub max_deviation_g: f64,
    pub probe: Probed,
    pub cases: Vec<Case>,
    pub checks: Vec<Check>,
}

/// The default references: K̂ with fx, fy scaled by 0.9 and by 1.1, and the principal
/// point moved by +5 % and −5 % of (2u0, 2v0).
pub fn default_references(k_hat: &Intrinsics) -> Result<Vec<Intrinsics>> {
    let (u0, v0) = k_hat.principal_point();
    Ok(vec![
        k_hat.perturbed(0.9, 0.9, 0.0, 0.0)?,
        k_hat.perturbed(1.1, 1.1, 0.0, 0.0)?,
        k_hat.perturbed(1.0, 1.0, 0.1 * u0, 0.1 * v0)?,
        k_hat.perturbed(1.0, 1.0, -0.1 * u0, -0.1 * v0)?,
    ])
}

/// What is sampled of a plan: G(t) and the probe points' s*(t), one time at a time, so
/// that a comparison holds two samples, never two sampled plans.
enum Sampled<'g> {
    /// The grid's points as points of Π.
    Path(Box<CollineationPath>, &'g [Vec3]),
    Features(Box<FeaturePlan>),
}

impl Sampled<'_> {
    /// G(t) and every probe point at t, into `points`.
    fn at(&self, t: f64, points: &mut Vec<[f64; 2]>, buffers: &mut SampleBuffers) -> Result<Mat3> {
        points.clear();
        match self {
            Sampled::Path(path, grid_points) => {
                let g = path.sample(t).g;
                points.extend(grid_points.iter().map(|x| {
                    let h = g * x;
                    [h.x / h.z, h.y / h.z]
                }));
                Ok(g)
            }
            Sampled::Features(plan) => {
                plan.sample_at(t, 1.0, buffers)?;
                points.extend(buffers.tracked_points().copied());
                Ok(plan.path.sample(t).g)
            }
        }
    }
}

/// A planned result reduced to what is compared.
struct Planned<'g> {
    motion: Motion,
    sampled: Sampled<'g>,
    rotation_part: Mat3,
    fit_residual: f64,
    candidates: usize,
    front: Option<bool>,
    warnings: Vec<Warning>,
}

fn grid(k: &Intrinsics) -> Vec<Vec3> {
    let (u0, v0) = k.principal_point();
    let mut out = Vec::with_capacity(25);
    for j in 0..5 {
        for i in 0..5 {
            out.push(Vec3::new(
                2.0 * u0 * i as f64 / 4.0,
                2.0 * v0 * j as f64 / 4.0,
                1.0,
            ));
        }
    }
    out
}

fn plan_with<'g>(
    probe: &Probe<'_>,
    k: &Intrinsics,
    motion: MotionRequest,
    tol: f64,
    grid_points: &'g [Vec3],
    normal: Option<Vec3>,
) -> Result<Planned<'g>> {
    match probe {
        Probe::Collineation(g0) => {
            let g = InitialCollineation::new(*g0)?;
            let hints = SelectionHints {
                normal,
                desired_points: grid_points,
                ..Default::default()
            };
            let path = CollineationPath::plan(&g, motion, Some(k), &hints, tol)?;
            let front = path.decomposition().map(|d| {
                let n = d.chosen().normal;
                grid_points.iter().all(|x| n.dot(&(k.inverse() * x)) > 0.0)
            });
            Ok(Planned {
                motion: path.motion(),
                rotation_part: path.rotation_part(),
                fit_residual: path.fit_residual(),
                candidates: path.decomposition().map_or(1, |d| d.candidates.len()),
                front,
                warnings: path.warnings().to_vec(),
                sampled: Sampled::Path(Box::new(path), grid_points),
            })
        }
        Probe::Points(input) => {
            let mut input = (**input).clone();
            input.k = Some(k);
            input.motion = motion;
            input.tolerance = tol;
            let plan: FeaturePlan = features::plan(&input)?;
            let front = plan.path.decomposition().map(|d| {
                let n = d.chosen().normal;
                input
                    .desired
                    .iter()
                    .all(|p: &Point| n.dot(&(k.inverse() * Vec3::new(p.x, p.y, 1.0))) > 0.0)
            });
            Ok(Planned {
                motion: plan.path.motion(),
                rotation_part: plan.path.rotation_part(),
                fit_residual: plan.path.fit_residual(),
                candidates: plan.path.decomposition().map_or(1, |d| d.candidates.len()),
                front,
                warnings: plan.path.warnings().to_vec(),
                sampled: Sampled::Features(Box::new(plan)),
            })
        }
    }
}

/// The largest relative deviation of G(t), the largest pixel deviation of a probe point
/// and its time, between `base` and `other` over `times` (sampled together, one time at a
/// time).
fn deviations(
    base: &Sampled<'_>,
    other: &Sampled<'_>,
    times: &Times,
    deadline: Deadline,
) -> Result<(f64, f64, f64)> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let (mut buffers_a, mut buffers_b) = (SampleBuffers::default(), SampleBuffers::default());
    let (mut max_g, mut max_px, mut at_t) = (0.0f64, 0.0, 0.0);
    for (k, t) in times.iter().enumerate() {
        if k % 256 == 0 {
            deadline.check()?;
        }
        let g_a = base.at(t, &mut a, &mut buffers_a)?;
        let g_b = other.at(t, &mut b, &mut buffers_b)?;
        max_g = max_g.max(relative_distance(&g_b, &g_a));
        for (p, q) in a.iter().zip(&b) {
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d > max_px {
                max_px = d;
                at_t = t;
            }
        }
    }
    Ok((max_g, max_px, at_t))
}

/// How the plans are made and compared.
#[derive(Debug, Clone, Copy)]
pub struct Comparison<'a> {
    pub motion: MotionRequest,
    /// Relative tolerance of `auto`.
    pub tolerance: f64,
    pub times: &'a Times,
    /// Pixel deviation up to which the plan counts as invariant.
    pub tolerance_px: f64,
    /// The caller's rough n*, to choose among decompositions (a points probe carries
    /// its own, in its input).
    pub normal_hint: Option<Vec3>,
    pub deadline: Deadline,
}

/// Plan with `k_hat` and with every reference; compare.
pub fn validate(
    probe: &Probe<'_>,
    k_hat: &Intrinsics,
    references: &[Intrinsics],
    comparison: &Comparison<'_>,
) -> Result<Report> {
    let Comparison {
        motion,
        tolerance,
        times,
        tolerance_px,
        normal_hint,
        deadline,
    } = *comparison;
    if !(tolerance_px.is_finite() && tolerance_px >= 0.0) {
        return Err(GeometryError::invalid(
            "tolerance_px",
            "must be a number ≥ 0",
        ));
    }
    if references.is_empty() {
        return Err(GeometryError::invalid(
            "references",
            "give at least one reference calibration, or omit the field",
        ));
    }
    let grid_points = match probe {
        Probe::Collineation(_) => grid(k_hat),
        Probe::Points(_) => Vec::new(),
    };
    let base = plan_with(probe, k_hat, motion, tolerance, &grid_points, normal_hint)?;
    let mut cases = Vec::with_capacity(references.len());
    let mut rotation_part_change: f64 = 0.0;
    let mut failures = 0;
    for r in references {
        deadline.check()?;
        match plan_with(probe, r, motion, tolerance, &grid_points, normal_hint)
            .and_then(|p| deviations(&base.sampled, &p.sampled, times, deadline).map(|d| (p, d)))
        {
            Ok((p, (max_g, max_px, at_t))) => {
                rotation_part_change = rotation_part_change
                    .max(relative_distance(&p.rotation_part, &base.rotation_part));
                cases.push(Case {
                    k: *r.matrix(),
                    max_deviation_px: max_px,
                    max_deviation_g: max_g,
                    at_t,
                    error: None,
                });
            }
            Err(GeometryError::DeadlinePassed) => return Err(GeometryError::DeadlinePassed),
            Err(e) => {
                failures += 1;
                cases.push(Case {
                    k: *r.matrix(),
                    max_deviation_px: 0.0,
                    max_deviation_g: 0.0,
                    at_t: 0.0,
                    error: Some(e.to_string()),
                });
            }
        }
    }
    let max_deviation_px = cases.iter().map(|c| c.max_deviation_px).fold(0.0, f64::max);
    let max_deviation_g = cases.iter().map(|c| c.max_deviation_g).fold(0.0, f64::max);
    let mut checks = vec![
        Check {
            name: "g0_finite_and_invertible",
            ok: true,
            detail: "G0 is finite and well conditioned".into(),
        },
        Check {
            name: "motion_class_consistent_with_g0",
            ok: base.fit_residual <= tolerance.max(1e-9),
            detail: format!(
                "resolved as {}; G0 departs from that class by {:.3e} (relative)",
                base.motion.as_str(),
                base.fit_residual
            ),
        },
        Check {
            name: "references_planned",
            ok: failures == 0,
            detail: format!(
                "{} of {} reference calibrations gave a plan",
                references.len() - failures,
                references.len()
            ),
        },
        Check {
            name: "rotation_part_independent_of_k",
            ok: rotation_part_change <= 1e-9,
            detail: format!(
                "K R0 K⁻¹ moved by {rotation_part_change:.3e} (relative) across the references; \
                 Proposition 3's assumptions (3)–(5) would make it 0"
            ),
        },
    ];
    if base.motion == Motion::General {
        checks.push(Check {
            name: "decomposition_valid",
            ok: base.candidates >= 1,
            detail: format!("{} physically valid candidate(s) with K̂", base.candidates),
        });
        checks.push(Check {
            name: "points_in_front_of_camera",
            ok: base.front.unwrap_or(true),
            detail: "n*ᵀ K̂⁻¹ x*ᵢ > 0 for every probe point".into(),
        });
    }
    let half_turn: Vec<String> = base
        .warnings
        .iter()
        .filter(|w| matches!(w, Warning::HalfTurn))
        .map(Warning::to_string)
        .collect();
    checks.push(Check {
        name: "single_geodesic",
        ok: half_turn.is_empty(),
        detail: if half_turn.is_empty() {
            "the rotation angle is below π: one shortest geodesic".into()
        } else {
            half_turn.join("; ")
        },
    });
    if base.motion == Motion::General {
        let ambiguous: Vec<String> = base
            .warnings
            .iter()
            .filter(|w| matches!(w, Warning::AmbiguousDecomposition { .. }))
            .map(Warning::to_string)
            .collect();
        checks.push(Check {
            name: "decomposition_unambiguous",
            ok: ambiguous.is_empty(),
            detail: if ambiguous.is_empty() {
                "the decomposition was settled".into()
            } else {
                ambiguous.join("; ")
            },
        });
    }
    Ok(Report {
        motion: base.motion,
        invariant: failures == 0 && max_deviation_px <= tolerance_px,
        max_deviation_px,
        max_deviation_g,
        probe: match probe {
            Probe::Collineation(_) => Probed::Grid,
            Probe::Points(_) => Probed::Points,
        },
        cases,
        checks,
    })
}
/// What a caller asks of /validate: K̂, the references (the defaults when none), the
/// probe (`g0`, `points`, or both: then the points planned with that G0), the times.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidateRequest {
    pub k_hat: Mat3,
    pub references: Option<Vec<Mat3>>,
    pub motion: MotionRequest,
    pub tolerance: Option<f64>,
    pub normal_hint: Option<[f64; 3]>,
    pub g0: Option<Mat3>,
    /// The probe points: initial and desired.
    pub points: Option<(PointArray<Point>, PointArray<Point>)>,
    pub timing: Timing,
    /// Pixel deviation up to which the plan counts as invariant (1e-3 when not given).
    pub tolerance_px: Option<f64>,
}

/// A /validate request, whole: check, plan with K̂ and each reference, compare.
pub fn run(req: &ValidateRequest, bounds: &Bounds, deadline: Deadline) -> Result<Report> {
    let (times, _) = req.timing.clone().resolve(bounds.max_samples)?;
    let k_hat = Intrinsics::new(req.k_hat, "k_hat")?;
    let references = match &req.references {
        Some(list) if list.len() > bounds.max_references => {
            return Err(GeometryError::invalid(
                "references",
                format!(
                    "at most {} reference calibrations per request, got {}",
                    bounds.max_references,
                    list.len()
                ),
            ))
        }
        Some(list) => list
            .iter()
            .enumerate()
            .map(|(i, m)| Intrinsics::new(*m, &format!("references[{i}]")))
            .collect::<Result<Vec<_>>>()?,
        None => default_references(&k_hat)?,
    };
    let tolerance = check_tolerance(req.tolerance.unwrap_or(DEFAULT_TOLERANCE))?;
    let normal_hint = req
        .normal_hint
        .map(|v| vector(v, "normal_hint"))
        .transpose()?;
    let probe = match (req.g0, &req.points) {
        (None, None) => return Err(GeometryError::invalid("g0", "give `g0`, `points`, or both")),
        (Some(g), None) => Probe::Collineation(g),
        // With points, they are the probe; a given G0 is the one they are planned with.
        (g0, Some((initial, desired))) => {
            if times.len().saturating_mul(initial.len()) > bounds.max_output {
                return Err(GeometryError::invalid(
                    "samples",
                    format!(
                        "samples × points exceeds the output limit of {}",
                        bounds.max_output
                    ),
                ));
            }
            Probe::Points(Box::new(FeatureInput {
                g0,
                motion: req.motion,
                normal_hint,
                tolerance,
                deadline,
                ..FeatureInput::of_matches(initial, desired)
            }))
        }
    };
    let comparison = Comparison {
        motion: req.motion,
        tolerance,
        times: &times,
        tolerance_px: req.tolerance_px.unwrap_or(1e-3),
        normal_hint,
        deadline,
    };
    validate(&probe, &k_hat, &references, &comparison)
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::*;

    #[test]
    fn a_validation_stops_at_its_deadline() {
        let bounds = Bounds {
            max_samples: 10_000,
            max_output: 1_000_000,
            max_references: 1_000_000,
        };
        let k_hat = Mat3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        let req = ValidateRequest {
            k_hat,
            references: Some(vec![k_hat; 100_000]),
            motion: MotionRequest::Auto,
            tolerance: None,
            normal_hint: None,
            g0: Some(Mat3::new(
                0.4603, 0.4145, -597.3284, -0.2476, 0.6107, -376.0835, -0.0001, 0.0006, -1.5281,
            )),
            points: None,
            timing: Timing {
                samples: Some(11),
                ..Timing::default()
            },
            tolerance_px: None,
        };
        let start = Instant::now();
        let e = run(
            &req,
            &bounds,
            Deadline::at(start + Duration::from_millis(50)),
        )
        .unwrap_err();
        assert_eq!(e, GeometryError::DeadlinePassed);
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            start.elapsed()
        );
    }
}

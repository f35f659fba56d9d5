//! The pipeline's stages in order: check the input, find the inliers, estimate G0 and
//! the plane, plan the collineation path, choose the epipole, fit βᵢ.

use super::beta::{fit_beta, plan_path, trajectory_epipole};
use super::input::{FeatureInput, Plane, EPIPOLE_SCALE_RANGE};
use super::lines::PlannedLine;
use super::matches::{check_points, duplicates};
use super::plan::FeaturePlan;
use super::reference::reference_plane;
use super::reference::{reference_with_lines, PointMasks, WithLines};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::consensus::subset;
use crate::geometry::estimation::lines::{line_errors, LineMatch};
use crate::geometry::estimation::robust;
use crate::geometry::estimation::InlierThreshold;
use crate::geometry::linalg::{Mat3, PointArray, Vec3};
use robust::{robust_inliers, RobustFit};

/// Plan the features, stage by stage: check the input, find the inliers, estimate G0
/// and the plane, plan the collineation path (decomposition), choose the epipole, fit βᵢ.
/// Sampling ([`FeaturePlan::trajectories`]) and the visibility check follow.
pub fn plan(input: &FeatureInput<'_>) -> Result<FeaturePlan> {
    check_input(input)?;
    let n = input.initial.len();
    let WithLines {
        reference,
        estimated,
        inliers,
        line_inliers,
        robust,
    } = if input.lines.is_empty() {
        let masks = inlier_mask(input)?;
        input.deadline.check()?;
        WithLines {
            reference: reference_plane(input, &masks)?,
            estimated: masks.estimated,
            inliers: masks.inliers,
            line_inliers: Vec::new(),
            robust: masks.robust,
        }
    } else {
        // Fewer than 4 points: the points and lines decide together.
        let masks = (n >= 4).then(|| inlier_mask(input)).transpose()?;
        input.deadline.check()?;
        reference_with_lines(input, masks)?
    };
    input.deadline.check()?;
    // The points, then the two desired points of each line: all travel as points do.
    let desired_h: PointArray<Vec3> = input
        .desired
        .iter()
        .chain(input.lines.iter().flat_map(|l| l.desired()))
        .map(|p| Vec3::new(p.x, p.y, 1.0))
        .collect();
    let mut tracked = estimated.clone();
    tracked.extend(line_inliers.iter().flat_map(|&k| [k, k]));
    let path = plan_path(input, &reference, &tracked, &desired_h)?;
    let (epipole, epipole_source) = trajectory_epipole(&path, reference.epipole);
    let path = path.with_epipole(epipole);
    let coplanar = matches!(reference.plane, Plane::Coplanar);
    let line_epipole = epipole.filter(|_| !coplanar);
    let (mut beta, residual_px) =
        fit_beta(path.initial(), line_epipole, &desired_h[..n], input.initial)?;
    let lines = plan_lines(
        path.initial(),
        line_epipole.as_ref(),
        input.lines,
        &line_inliers,
    )?;
    beta.extend(lines.iter().flat_map(|l| l.beta));
    Ok(FeaturePlan {
        path,
        g0_source: reference.g0_source,
        plane: reference.plane,
        epipole,
        epipole_source,
        beta,
        residual_px,
        inliers,
        lines,
        plane_evidence: reference.evidence,
        robust,
        warnings: reference.warnings,
        point_count: n,
        desired_h,
        estimated,
        constrained: None,
    })
}

/// Stage 6 for lines: each line's β and orientation ([`PlannedLine::new`]).
fn plan_lines(
    g0: &Mat3,
    epipole: Option<&Vec3>,
    lines: &[LineMatch],
    inliers: &[bool],
) -> Result<Vec<PlannedLine>> {
    // Each line's error under G0, with one inverse of G0 for all (unused with an epipole).
    let errors: Vec<f64> = match epipole {
        Some(_) => vec![0.0; lines.len()],
        None => line_errors(g0, lines).collect(),
    };
    lines
        .iter()
        .zip(inliers)
        .zip(errors)
        .enumerate()
        .map(|(j, ((line, &inlier), error))| {
            PlannedLine::new(g0, epipole, line, error, inlier).ok_or_else(|| {
                GeometryError::degenerate(
                    format!("lines[{j}]"),
                    "its points map to one point or to infinity at t = 0: G0 does not fit the line",
                )
            })
        })
        .collect()
}

/// Stage 1: the points and options are usable.
fn check_input(input: &FeatureInput<'_>) -> Result<()> {
    // With lines, points are optional: 4 features in all.
    let min_points = if input.lines.is_empty() { 4 } else { 0 };
    check_points(
        input.initial,
        input.desired,
        input.robust.is_some(),
        min_points,
    )?;
    let n = input.initial.len();
    if !input.lines.is_empty() && n + input.lines.len() < 4 {
        return Err(GeometryError::invalid(
            "lines",
            format!(
                "at least 4 features are needed, points and lines together: got {n} points and \
                 {} lines",
                input.lines.len()
            ),
        ));
    }
    if input
        .coplanar_tolerance_px
        .is_some_and(|t| !(t.is_finite() && t > 0.0))
    {
        return Err(GeometryError::invalid(
            "coplanar_tolerance_px",
            "must be a number > 0",
        ));
    }
    if input.noise_px.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(GeometryError::invalid("noise_px", "must be a number > 0"));
    }
    if let Some(p) = input.plane_points {
        if let Some(&bad) = p.iter().find(|&&i| i >= n) {
            return Err(GeometryError::invalid(
                "plane_points",
                format!("index {bad} is out of range (there are {n} points)"),
            ));
        }
        if p[0] == p[1] || p[1] == p[2] || p[0] == p[2] {
            return Err(GeometryError::invalid(
                "plane_points",
                "the three indices must be distinct",
            ));
        }
    }
    if let Some(e) = input.epipole {
        let largest = e.amax();
        if !e.iter().all(|v| v.is_finite()) || largest == 0.0 {
            return Err(GeometryError::invalid(
                "epipole",
                "must be a finite, non-zero homogeneous point",
            ));
        }
        // β comes from |e × x0|², which underflows or overflows far from 1 (the
        // norm of 1e-200 · e is 0), and βᵢ is given in the epipole's own scale.
        if !EPIPOLE_SCALE_RANGE.contains(&largest) {
            return Err(GeometryError::invalid(
                "epipole",
                format!(
                    "its largest entry, {largest:e}, is too far from 1 to compute with: give the \
                     same point at another scale (divided by {largest:e}, say), β follows it"
                ),
            ));
        }
    }
    Ok(())
}

/// Stage 2: the matches the estimation uses (the inliers, all of them without `robust`,
/// less the exact duplicates of earlier ones, which robust estimation merges), the
/// inliers reported (a duplicate is what its original is), what robust estimation
/// used, the calibrated F it found, the plane it kept beside parallax and the homography
/// of a plane's mask.
fn inlier_mask(input: &FeatureInput<'_>) -> Result<PointMasks> {
    let n = input.initial.len();
    // Masks that robust estimation did not narrow: no calibrated F, no plane.
    let unnarrowed = |mask: Vec<bool>, robust| PointMasks {
        estimated: mask.clone(),
        inliers: mask,
        robust,
        calibrated: None,
        plane: None,
        homography: None,
    };
    let masks = match (input.held_inliers, input.robust) {
        (Some((mask, report)), _) if mask.len() == n => unnarrowed(mask.to_vec(), report),
        (_, Some(InlierThreshold::Pixels(t))) if !(t.is_finite() && t > 0.0) => {
            return Err(GeometryError::invalid(
                "robust.threshold_px",
                "must be a number > 0",
            ))
        }
        (_, Some(threshold)) => {
            let copy_of = duplicates(input.initial, input.desired);
            let unique: Vec<usize> = (0..n).filter(|&j| copy_of[j].is_none()).collect();
            let (d, i) = subset(input.desired, input.initial, &unique);
            // The plane points as indices into the merged matches.
            let plane_points = input.plane_points.and_then(|p| {
                let at = |j: usize| unique.binary_search(&copy_of[j].unwrap_or(j)).ok();
                Some([at(p[0])?, at(p[1])?, at(p[2])?])
            });
            let RobustFit {
                mask,
                mut report,
                calibrated,
                plane,
                homography,
            } = robust_inliers(
                &d,
                &i,
                threshold,
                input.noise_px,
                plane_points,
                input.k.map(|k| (k.matrix(), k.inverse())),
                input.deadline,
            )?;
            report.merged = n - unique.len();
            // A mask over the merged matches as one over all of them, copies left out.
            let widen = |mask: &[bool]| {
                let mut all = vec![false; n];
                for (&j, &m) in unique.iter().zip(mask) {
                    all[j] = m;
                }
                all
            };
            let estimated = widen(&mask);
            PointMasks {
                inliers: (0..n).map(|j| estimated[copy_of[j].unwrap_or(j)]).collect(),
                estimated,
                robust: Some(report),
                calibrated,
                plane: plane.map(|p| widen(&p)),
                homography,
            }
        }
        (_, None) => unnarrowed(vec![true; n], None),
    };
    let count = masks.estimated.iter().filter(|&&m| m).count();
    if count < 4 {
        return Err(GeometryError::degenerate(
            "points",
            format!("only {count} inliers: at least 4 are needed"),
        ));
    }
    Ok(masks)
}

//! Stage 3 of the pipeline: G0 and the reference plane, from the request or the matches,
//! and the epipole the data give.

use super::input::{FeatureInput, Plane, Source, DEFAULT_COPLANAR_TOLERANCE_PX};
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::estimation::consensus::kept;
use crate::geometry::estimation::coplanarity::{self, PlaneEvidence, PlaneTest};
use crate::geometry::estimation::epipolar::determined;
use crate::geometry::estimation::five_point::{calibrated_fundamental, MIN_MATCHES};
use crate::geometry::estimation::lines::{
    estimate_homography_with_lines, line_errors, refine_with_lines, robust_features, LineMatch,
};
use crate::geometry::estimation::noise_scale::CHI2_2;
use crate::geometry::estimation::robust::dominant_plane;
use crate::geometry::estimation::{
    self, estimate_homography, homography_sampson_squared, plane_homography, transfer_error, Point,
};
use crate::geometry::estimation::{InlierThreshold, RobustModel, RobustReport};
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::collineation::InitialCollineation;
use crate::geometry::warning::{Undetermined, Warning};

/// The homography of a coplanar target: under `robust`, from 40 inliers on, refitted to
/// those within 2 px (or 6 σ̂) of the plane that holds most of them. The robust loop may
/// keep matches that F's band holds by chance; the plane test saw a plane, and they are
/// not on it. Where the robust loop took a homography's mask (`model`), that plane is
/// `h`'s own (MSAC found no other in 37 of 37 of bench/sift.py's single planes), so no
/// MSAC is run again; and `h` itself where it holds them all.
fn face_homography(
    input: &FeatureInput<'_>,
    (desired, initial): (&[Point], &[Point]),
    h: Mat3,
    evidence: Option<PlaneEvidence>,
    model: Option<RobustModel>,
) -> Mat3 {
    if input.robust.is_none() || desired.len() < FACE_MIN_MATCHES {
        return h;
    }
    let tau = FACE_PX.max(6.0 * evidence.map_or(0.0, |e| e.noise_px));
    let face = match model {
        Some(RobustModel::Homography) => {
            let on = |(d, i): (&Point, &Point)| transfer_error(&h, d, i) <= tau;
            let m: Vec<bool> = desired.iter().zip(initial).map(on).collect();
            if m.iter().all(|&x| x) {
                return h;
            }
            Some(m)
        }
        _ => dominant_plane(desired, initial, tau, input.deadline),
    };
    face.filter(|m| m.iter().filter(|&&x| x).count() * 2 >= desired.len())
        .and_then(|m| estimate_homography(&kept(desired, &m), &kept(initial, &m)).ok())
        .unwrap_or(h)
}

/// Inliers from which the dominant plane gives a virtual plane's three points, and a
/// coplanar target's homography under `robust` ([`face_homography`]).
const FACE_MIN_MATCHES: usize = 40;

/// The transfer error within which a match lies on the dominant plane (px).
const FACE_PX: f64 = 2.0;

/// Indices of the three points spanning the largest triangle (exact up to 64 points,
/// by coordinate ascent beyond).
pub fn largest_triangle(points: &[Point], candidates: &[usize]) -> Option<[usize; 3]> {
    let area = |a: usize, b: usize, c: usize| {
        let (u, v) = (points[b] - points[a], points[c] - points[a]);
        (u.x * v.y - u.y * v.x).abs()
    };
    let n = candidates.len();
    if n < 3 {
        return None;
    }
    let mut best = (0.0, [candidates[0], candidates[1], candidates[2]]);
    if n <= 64 {
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let a = area(candidates[i], candidates[j], candidates[k]);
                    if a > best.0 {
                        best = (a, [candidates[i], candidates[j], candidates[k]]);
                    }
                }
            }
        }
    } else {
        let c = candidates
            .iter()
            .fold(Point::zeros(), |s, &i| s + points[i])
            / n as f64;
        let far = |from: Point, skip: &[usize]| {
            candidates
                .iter()
                .copied()
                .filter(|i| !skip.contains(i))
                .max_by(|&a, &b| {
                    (points[a] - from)
                        .norm()
                        .total_cmp(&(points[b] - from).norm())
                })
        };
        let a = far(c, &[])?;
        let b = far(points[a], &[a])?;
        let mut tri = [
            a,
            b,
            candidates.iter().copied().find(|&i| i != a && i != b)?,
        ];
        for _ in 0..4 {
            for slot in 0..3 {
                let (p, q) = (tri[(slot + 1) % 3], tri[(slot + 2) % 3]);
                if let Some(&best_i) = candidates
                    .iter()
                    .filter(|&&i| i != p && i != q)
                    .max_by(|&&x, &&y| area(p, q, x).total_cmp(&area(p, q, y)))
                {
                    tri[slot] = best_i;
                }
            }
        }
        best = (area(tri[0], tri[1], tri[2]), tri);
    }
    (best.0 > 0.0).then_some(best.1)
}

/// What stage 3 found: G0, the plane it belongs to, and an epipole from the data (with
/// the pixel F it came from, where a virtual plane was built on that F).
pub(super) struct Reference {
    pub(super) g0: InitialCollineation,
    pub(super) g0_source: Source,
    pub(super) plane: Plane,
    pub(super) epipole: Option<(Vec3, Source)>,
    pub(super) fundamental: Option<Mat3>,
    pub(super) evidence: Option<PlaneEvidence>,
    pub(super) warnings: Vec<Warning>,
}

/// Stage 3: G0 and its plane, given or estimated (the coplanar homography, or a virtual
/// plane through three points with the epipole of F: docs/MATH.md, "Features").
pub(super) fn reference_plane(input: &FeatureInput<'_>, masks: &PointMasks) -> Result<Reference> {
    let (inliers, calibrated) = (&masks.estimated[..], masks.calibrated.as_ref());
    let model = masks.robust.map(|r| r.model);
    let (initial, desired) = (input.initial, input.desired);
    let (d_in, i_in) = (kept(desired, inliers), kept(initial, inliers));
    // Plane or not: the caller's tolerance when given, else the data's test (with ≥ 10
    // points), else the default tolerance.
    let mut evidence = None;
    let mut fits_all = |g: &Mat3| {
        let by_tolerance = |tol_px: f64| {
            d_in.iter()
                .zip(i_in.iter())
                .all(|(d, i)| transfer_error(g, d, i) <= tol_px)
        };
        match input.coplanar_tolerance_px {
            Some(tol_px) => by_tolerance(tol_px),
            None => {
                // The caller's noise at every n; else the data's (≥ 10 matches), else the
                // default noise (5–9); 4 matches always fit a homography.
                let tested = match input.noise_px {
                    Some(sigma) => {
                        coplanarity::plane_evidence_with_noise(g, &d_in, &i_in, sigma, true)
                    }
                    None => match input.k {
                        Some(k) => coplanarity::plane_evidence_calibrated(
                            g,
                            &d_in,
                            &i_in,
                            (k.matrix(), k.inverse()),
                            calibrated,
                        ),
                        None => coplanarity::plane_evidence(g, &d_in, &i_in),
                    }
                    .or_else(|| {
                        coplanarity::plane_evidence_with_noise(
                            g,
                            &d_in,
                            &i_in,
                            coplanarity::DEFAULT_NOISE_PX,
                            false,
                        )
                    }),
                };
                match tested {
                    Some(e) => {
                        evidence = Some(e);
                        e.coplanar
                    }
                    None => by_tolerance(DEFAULT_COPLANAR_TOLERANCE_PX),
                }
            }
        }
    };
    let mut warnings = Vec::new();
    let mut data_epipole: Option<(Vec3, Source)> = input.epipole.map(|e| (e, Source::Given));
    // F refined on its Sampson errors (pixels, not algebra): the plane test's when it
    // fitted one to these matches, else fitted here.
    let estimate_epipole = |d: &[Point], i: &[Point], evidence: Option<PlaneEvidence>| {
        // The 8-point F (≥ 8 matches); with K, a calibrated camera's (5 degrees of
        // freedom), from the better of it and the five-point essential matrices.
        let fitted = match (evidence.and_then(|e| e.fundamental), d.len()) {
            (Some(fit), _) => Some(fit),
            (None, 8..) => Some(estimation::fit_fundamental(d, i)?),
            (None, _) => None,
        };
        let calibrated_test = evidence.is_some_and(|e| {
            matches!(
                e.test,
                PlaneTest::FisherCalibrated | PlaneTest::PairedCalibrated
            )
        });
        let (f, poses) = match (input.k, fitted) {
            // The calibrated test's F is this one already.
            (Some(_), Some((f, _))) if calibrated_test => (f, 1),
            (Some(k), fitted) => {
                let start = fitted.and_then(|f| determined(f).ok());
                calibrated_fundamental(d, i, k.matrix(), k.inverse(), start.as_ref())?
            }
            (None, Some(fitted)) => (determined(fitted)?, 1),
            (None, None) => (determined(estimation::fit_fundamental(d, i)?)?, 1),
        };
        let e = estimation::epipole_of(&f)
            .ok_or_else(|| GeometryError::degenerate("points", "no epipole from F"))?;
        Ok::<_, GeometryError>((f, e, poses))
    };
    let calibrated = input.k.is_some();
    let mut virtual_fundamental = None;
    let (g0, g0_source, plane) = match input.g0 {
        Some(g) => {
            if !fits_all(&g) && data_epipole.is_none() && d_in.len() >= 8 {
                // As without G0: points that do not determine F are said, not refused.
                match fundamental_undetermined(&g, &d_in, &i_in, evidence.as_ref(), calibrated) {
                    Some((why, _)) => warnings.push(Warning::EpipoleUndetermined(why)),
                    None => {
                        let (_, e, poses) = estimate_epipole(&d_in, &i_in, evidence)?;
                        warnings.extend(ambiguous(poses));
                        data_epipole = Some((e, Source::Estimated));
                    }
                }
            }
            (g, Source::Given, Plane::Given)
        }
        None => {
            // The robust loop's, where it fitted this one to these very matches.
            let h = match masks.homography {
                Some(h) => h,
                None => estimate_homography(&d_in, &i_in)?,
            };
            let coplanar = fits_all(&h);
            let h = if coplanar {
                face_homography(input, (&d_in, &i_in), h, evidence, model)
            } else {
                h
            };
            // Points that do not determine F (no parallax where a virtual plane is asked
            // for, at any n: a planar target, a pure rotation; too few matches, or too few
            // off the plane; an 8-point system with several null directions): the
            // homography of all of them is the plane.
            let undetermined = if coplanar {
                input
                    .plane_points
                    .is_some()
                    .then_some((Undetermined::NoParallax, h))
            } else if data_epipole.is_none() {
                fundamental_undetermined(&h, &d_in, &i_in, evidence.as_ref(), calibrated)
            } else {
                None
            };
            if let Some((why, plane)) = undetermined {
                warnings.push(Warning::EpipoleUndetermined(why));
                (plane, Source::Estimated, Plane::Coplanar)
            } else if coplanar && input.plane_points.is_none() {
                (h, Source::Estimated, Plane::Coplanar)
            } else {
                // F from the data, or the caller's epipole alone.
                let (e0, fundamental) = match data_epipole {
                    Some((e, _)) => (e, None),
                    None => {
                        let (f, e, poses) = estimate_epipole(&d_in, &i_in, evidence)?;
                        warnings.extend(ambiguous(poses));
                        data_epipole = Some((e, Source::Estimated));
                        (e, Some(f))
                    }
                };
                let idx_in: Vec<usize> = (0..desired.len()).filter(|&i| inliers[i]).collect();
                // Among many matches the virtual plane's three come from the plane that
                // holds most of them: a mismatch in F's band, or a point of tails, moved
                // onto F, would give a plane that may pass near a camera.
                let face = || -> Vec<usize> {
                    if idx_in.len() < FACE_MIN_MATCHES {
                        return idx_in.clone();
                    }
                    // A plane's mask over d_in (idx_in's order) as indices, if it holds enough.
                    let on = |m: &[bool]| -> Option<Vec<usize>> {
                        let f: Vec<usize> = idx_in
                            .iter()
                            .zip(m)
                            .filter(|(_, &k)| k)
                            .map(|(&i, _)| i)
                            .collect();
                        (f.len() >= idx_in.len() / 10).then_some(f)
                    };
                    // The robust loop's plane where it kept one beside parallax, else MSAC's.
                    let robust = masks.plane.as_ref().map(|p| idx_in.iter().map(|&i| p[i]));
                    robust
                        .and_then(|m| on(&m.collect::<Vec<bool>>()))
                        .or_else(|| {
                            dominant_plane(&d_in, &i_in, FACE_PX, input.deadline)
                                .and_then(|m| on(&m))
                        })
                        .unwrap_or_else(|| idx_in.clone())
                };
                let three = match input.plane_points {
                    Some(p) => p,
                    None => largest_triangle(desired, &face()).ok_or_else(|| {
                        GeometryError::degenerate(
                            "points",
                            "all points are collinear in the desired image",
                        )
                    })?,
                };
                let mut local = [0usize; 3];
                for (slot, &i) in local.iter_mut().zip(&three) {
                    *slot = idx_in.iter().position(|&j| j == i).ok_or_else(|| {
                        GeometryError::invalid(
                            "plane_points",
                            format!("points[{i}] is an outlier and cannot define the plane"),
                        )
                    })?;
                }
                // With F from the data the plane is the one F holds exactly; with the
                // caller's epipole alone, the least-squares plane through it.
                let g = match fundamental {
                    Some(f) => {
                        virtual_fundamental = Some(f);
                        estimation::plane_homography_of_fundamental(&f, &d_in, &i_in, local)?
                    }
                    None => plane_homography(&d_in, &i_in, &e0, local)?,
                };
                (g, Source::Estimated, Plane::Virtual(three))
            }
        }
    };
    Ok(Reference {
        g0: InitialCollineation::new(g0)?,
        g0_source,
        plane,
        epipole: data_epipole,
        fundamental: virtual_fundamental,
        evidence,
        warnings,
    })
}

/// The warning of a five-point pose that is not the only one to fit.
fn ambiguous(poses: usize) -> Option<Warning> {
    (poses > 1).then_some(Warning::AmbiguousRelativePose { poses })
}

/// Why the points, judged not coplanar, still do not determine F, if they do not, with
/// the homography to plan with: fewer than 8 of them (5 with K, `calibrated`), every
/// point but the worst-fitting one passing the test of the plane (only one point off
/// it: a plane and a point leave a family of F), or an 8-point system without a single
/// null direction.
pub(super) fn fundamental_undetermined(
    h: &Mat3,
    desired: &[Point],
    initial: &[Point],
    evidence: Option<&PlaneEvidence>,
    calibrated: bool,
) -> Option<(Undetermined, Mat3)> {
    // Judged off the plane, but too few for F (or E): the plane, said (a planar target
    // is not refused for its noise).
    let needed = if calibrated { MIN_MATCHES } else { 8 };
    if desired.len() < needed {
        let matches = desired.len();
        return Some((Undetermined::FewMatches { matches }, *h));
    }
    // A plane and one point leave a family of F, not of E: with K the pose is determined
    // (the plane's homography already gives it, up to the two decompositions the point
    // tells apart).
    if !calibrated && evidence.is_some() && desired.len() > coplanarity::MIN_POINTS {
        let worst = (0..desired.len()).max_by(|&a, &b| {
            let e = |j: usize| homography_sampson_squared(h, &desired[j], &initial[j]);
            e(a).total_cmp(&e(b))
        })?;
        let mut rest = vec![true; desired.len()];
        rest[worst] = false;
        let (d, i) = (kept(desired, &rest), kept(initial, &rest));
        if let Ok(plane) = estimate_homography(&d, &i) {
            if coplanarity::plane_evidence(&plane, &d, &i).is_some_and(|e| e.coplanar) {
                return Some((Undetermined::FewOffPlane { off_plane: 1 }, plane));
            }
        }
    }
    // The test's own F when it fitted one, else the 8-point system alone.
    let conditioning = match evidence.and_then(|e| e.fundamental) {
        Some((_, c)) => Ok(c),
        None => estimation::fundamental_linear(desired, initial).map(|(_, c)| c),
    };
    match conditioning {
        Ok(c) if c < estimation::DEGENERATE => Some((Undetermined::IllConditioned, *h)),
        _ => None,
    }
}

/// What stages 2–3 found with lines: the reference, the points' masks (as
/// `pipeline::inlier_mask` gives them), the lines' inliers and what robust estimation
/// used.
pub(super) struct WithLines {
    pub(super) reference: Reference,
    pub(super) estimated: Vec<bool>,
    pub(super) inliers: Vec<bool>,
    pub(super) line_inliers: Vec<bool>,
    pub(super) robust: Option<RobustReport>,
}

/// Points from which their homography starts the refinement with lines.
const POINTS_TO_START: usize = 8;

/// Stage 2's masks: the matches the estimation uses, the inliers reported, what robust
/// estimation used, with K the calibrated F it narrowed its mask to, the plane it kept
/// beside parallax, and the homography of the mask where that is a plane's
/// ([`RobustFit`](crate::geometry::estimation::robust::RobustFit)).
pub(super) struct PointMasks {
    pub(super) estimated: Vec<bool>,
    pub(super) inliers: Vec<bool>,
    pub(super) robust: Option<RobustReport>,
    pub(super) calibrated: Option<Mat3>,
    pub(super) plane: Option<Vec<bool>>,
    pub(super) homography: Option<Mat3>,
}

/// Stages 2–3 with lines: G0 and its plane as [`reference_plane`] gives them from the
/// points (`masks`: at least 4 of them), refit to the points and lines together when
/// the target is one plane; without `masks` (fewer than 4 points), the homography of
/// all features, robust over both when asked (a target of lines is a plane's unless G0
/// is given). Lines off the plane cannot be judged (two image lines are always the
/// images of some 3-D line): only a plane's lines can be outliers.
pub(super) fn reference_with_lines(
    input: &FeatureInput<'_>,
    masks: Option<PointMasks>,
) -> Result<WithLines> {
    let lines = input.lines;
    if let Some(masks) = masks {
        let mut reference = reference_plane(input, &masks)?;
        let PointMasks {
            estimated,
            inliers,
            robust,
            ..
        } = masks;
        let judged = reference.plane == Plane::Coplanar
            || (reference.plane == Plane::Given && reference.epipole.is_none());
        let line_inliers: Vec<bool> = match robust.as_ref().map(|r| r.threshold_px) {
            Some(t) if judged => line_errors(reference.g0.matrix(), lines)
                .map(|e| e <= t)
                .collect(),
            _ => vec![true; lines.len()],
        };
        if reference.plane == Plane::Coplanar && !lines.is_empty() {
            // From 8 points their homography is a fit that the lines only move by their
            // noise: it starts the refinement, no DLT again. Fewer points may fit it
            // exactly, and far off: the DLT of points and lines starts it.
            let g = if estimated.iter().filter(|&&k| k).count() >= POINTS_TO_START {
                refine_with_lines(
                    reference.g0.matrix(),
                    &kept(input.desired, &estimated),
                    &kept(input.initial, &estimated),
                    &kept_lines(lines, &line_inliers),
                )
            } else {
                homography_of(input, &estimated, &line_inliers)?
            };
            reference.g0 = InitialCollineation::new(g)?;
        }
        return Ok(WithLines {
            reference,
            estimated,
            inliers,
            line_inliers,
            robust,
        });
    }
    let n = input.initial.len();
    let (points, line_inliers, robust) = match input.robust {
        None => (vec![true; n], vec![true; lines.len()], None),
        Some(threshold) => {
            let t = match (threshold, input.noise_px) {
                (InlierThreshold::Pixels(t), _) => t,
                (InlierThreshold::FromNoise, Some(sigma)) => CHI2_2.2.sqrt() * sigma,
                (InlierThreshold::FromNoise, None) => {
                    return Err(GeometryError::invalid(
                        "robust.threshold_px",
                        "with fewer than 4 points the noise cannot be estimated from the \
                         matches: give `threshold_px`, or the noise as `noise_px`",
                    ))
                }
            };
            let (p, l) = match input.g0 {
                Some(g) => (
                    (0..n)
                        .map(|j| transfer_error(&g, &input.desired[j], &input.initial[j]) <= t)
                        .collect(),
                    line_errors(&g, lines).map(|e| e <= t).collect(),
                ),
                None => robust_features(input.desired, input.initial, lines, t, input.deadline)?,
            };
            let report = RobustReport {
                threshold_px: t,
                noise_px: None,
                merged: 0,
                model: RobustModel::Homography,
            };
            (p, l, Some(report))
        }
    };
    let (g0, g0_source, plane) = match input.g0 {
        Some(g) => (g, Source::Given, Plane::Given),
        None => (
            homography_of(input, &points, &line_inliers)?,
            Source::Estimated,
            Plane::Coplanar,
        ),
    };
    let reference = Reference {
        g0: InitialCollineation::new(g0)?,
        g0_source,
        plane,
        epipole: input.epipole.map(|e| (e, Source::Given)),
        fundamental: None,
        evidence: None,
        warnings: Vec::new(),
    };
    Ok(WithLines {
        reference,
        estimated: points.clone(),
        inliers: points,
        line_inliers,
        robust,
    })
}

/// The lines `mask` keeps.
fn kept_lines(lines: &[LineMatch], mask: &[bool]) -> Vec<LineMatch> {
    lines
        .iter()
        .zip(mask)
        .filter_map(|(l, &k)| k.then_some(*l))
        .collect()
}

/// The homography of the kept points and lines (docs/MATH.md, "Lines").
fn homography_of(input: &FeatureInput<'_>, points: &[bool], lines: &[bool]) -> Result<Mat3> {
    estimate_homography_with_lines(
        &kept(input.desired, points),
        &kept(input.initial, points),
        &kept_lines(input.lines, lines),
    )
}

//! Decomposition of a Euclidean homography H = R + (b/d*) n*ᵀ (eq. (2)) into its
//! candidate solutions, after Faugeras & Lustman by the SVD of H (the construction of
//! Ma, Soatto, Košecká & Sastry, *An Invitation to 3-D Vision*, §5.3.3), with the
//! visibility test and the selection rules of docs/MATH.md item 4.

use smallvec::{smallvec, SmallVec};

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{Mat3, Vec3};
use crate::geometry::path::rotation::{log_so3, nearest_rotation, skew};

/// √(σ₁² − σ₃²) of the normalized homography below which it is a rotation alone.
const ROTATION_ONLY: f64 = 1e-6;

/// One solution (R0, b0/d*, n*) of H = R0 + (b0/d*) n*ᵀ.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// R0, a proper rotation.
    pub rotation: Mat3,
    /// Rotation vector (axis · angle) of R0.
    pub rotation_vector: Vec3,
    /// b0/d*.
    pub translation: Vec3,
    /// n*, unit.
    pub normal: Vec3,
}

/// The candidates of one decomposition: at most four, kept inline (no allocation).
pub type Candidates = SmallVec<[Candidate; 4]>;

/// Why a candidate was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelectionReason {
    /// Only one physically valid solution.
    Unique,
    /// The candidate whose normal is closest to the caller's hint.
    NormalHint,
    /// The candidate whose K̂ b0 is parallel to the epipole; where two are, for a virtual
    /// plane built on the data's F, the one whose pose is F's.
    Epipole,
    /// No outside information: the normal closest to the optical axis.
    ClosestToOpticalAxis,
}

impl SelectionReason {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Unique => "unique",
            Self::NormalHint => "normal_hint",
            Self::Epipole => "epipole",
            Self::ClosestToOpticalAxis => "closest_to_optical_axis",
        }
    }
}

/// All physically valid candidates, the choice and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    pub candidates: Candidates,
    pub selected: usize,
    pub reason: SelectionReason,
    /// True when more than one candidate remains and nothing outside H settles it
    /// (or the outside information fits two candidates equally well).
    pub ambiguous: bool,
    /// Reference points the candidates kept put behind the desired camera (0 but under
    /// noise, which the majority outvotes).
    pub behind: usize,
}

impl Decomposition {
    pub fn chosen(&self) -> &Candidate {
        &self.candidates[self.selected]
    }
}

/// Every solution of H = R + t nᵀ (up to four, H with σ₂ = 1 and det H > 0).
///
/// When σ₁ ≈ σ₃ (no translation) a single solution R = H, t = 0, n = (0, 0, 1) is
/// returned: the normal is then unobservable and does not enter the path.
pub fn all_solutions(h: &Mat3) -> Result<Candidates> {
    let svd = h.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or_else(|| GeometryError::degenerate("g0", "the SVD of the homography failed"))?;
    // nalgebra sorts singular values in decreasing order.
    let s = svd.singular_values;
    let (s1, s3) = (s[0] / s[1], s[2] / s[1]);
    let hn = h / s[1];
    let v1: Vec3 = v_t.row(0).transpose();
    let v2: Vec3 = v_t.row(1).transpose();
    let v3: Vec3 = v_t.row(2).transpose();
    let (a, b) = (
        (1.0 - s3 * s3).max(0.0).sqrt(),
        (s1 * s1 - 1.0).max(0.0).sqrt(),
    );
    let c = (s1 * s1 - s3 * s3).sqrt();
    // Equal singular values: a rotation homography (b0 = 0). c ≈ √(2 |b0/d*|) for a
    // translation, and rounding alone makes c about 1e-8: below 1e-6, the translation
    // (under 1e-12 d*) is not in G0, and the rotation is unique.
    if c < ROTATION_ONLY {
        let rotation = nearest_rotation(&hn).ok_or_else(|| {
            GeometryError::degenerate("g0", "the homography has no rotation part")
        })?;
        return Ok(smallvec![candidate(
            rotation,
            Vec3::zeros(),
            Vec3::new(0.0, 0.0, 1.0),
        )]);
    }
    let mut out = Candidates::new();
    for u in [(v1 * a + v3 * b) / c, (v1 * a - v3 * b) / c] {
        let hv2 = hn * v2;
        let hu = hn * u;
        let basis = Mat3::from_columns(&[v2, u, v2.cross(&u)]);
        let image = Mat3::from_columns(&[hv2, hu, hv2.cross(&hu)]);
        let Some(r) = nearest_rotation(&(image * basis.transpose())) else {
            continue;
        };
        let n = v2.cross(&u).normalize();
        let t = (hn - r) * n;
        out.push(candidate(r, t, n));
        out.push(candidate(r, -t, -n));
    }
    dedupe(&mut out);
    if out.is_empty() {
        return Err(GeometryError::degenerate(
            "g0",
            "the homography could not be decomposed",
        ));
    }
    Ok(out)
}

fn candidate(rotation: Mat3, translation: Vec3, normal: Vec3) -> Candidate {
    Candidate {
        rotation,
        rotation_vector: log_so3(&rotation).0,
        translation,
        normal,
    }
}

fn dedupe(c: &mut Candidates) {
    let mut i = 0;
    while i < c.len() {
        let dup = (0..i).any(|j| {
            (c[i].rotation - c[j].rotation).norm()
                + (c[i].translation - c[j].translation).norm()
                + (c[i].normal - c[j].normal).norm()
                < 1e-9
        });
        if dup {
            c.remove(i);
        } else {
            i += 1;
        }
    }
}

/// What outside information there is to pick a candidate with.
#[derive(Debug, Clone, Default)]
pub struct Evidence<'a> {
    /// Rays K̂⁻¹x* of the observed reference points in the desired image; when empty,
    /// the optical axis (0, 0, 1) stands in for them.
    pub rays: &'a [Vec3],
    /// The caller's rough n*.
    pub normal_hint: Option<Vec3>,
    /// The epipole mapped by K̂⁻¹ (the direction of b0 in F).
    pub epipole_direction: Option<Vec3>,
    /// K̂ᵀ F K̂ of the F the homography was built on (any scale): the relative pose.
    pub essential: Option<Mat3>,
}

/// Relative score gap under which two candidates count as equally supported.
const TIE: f64 = 1e-6;
/// The gap in |cos| between the candidates' translations and the epipole above which the
/// epipole picks one (the wrong candidate's translation is off by a finite angle; a
/// noisy epipole's error is a few milliradians).
const EPIPOLE_GAP: f64 = 0.01;

/// Decompose, drop the candidates that put the reference points behind the desired
/// camera (n*ᵀ K̂⁻¹ x*ᵢ > 0, docs/MATH.md item 4; where none puts all in front, those
/// that put the most, when that is most of them, counted in `behind`) and select: the
/// epipole when it tells the candidates apart, then the normal hint, then the normal
/// closest to the optical axis. An epipole that tells apart the candidates putting most
/// of the points in front (not only the most) chooses among those.
pub fn decompose(h: &Mat3, evidence: &Evidence<'_>) -> Result<Decomposition> {
    let all = all_solutions(h)?;
    let axis = [Vec3::new(0.0, 0.0, 1.0)];
    let rays = if evidence.rays.is_empty() {
        &axis[..]
    } else {
        evidence.rays
    };
    // Every point in front where a candidate has them so. Else noise decides (a normal
    // the data barely show, as under a small translation, or a point seen nearly
    // edge-on): the candidates that put the most in front, when that is most of them.
    let in_front = |c: &Candidate| rays.iter().filter(|m| c.normal.dot(m) > 0.0).count();
    let most = all
        .iter()
        .filter(|c| c.translation != Vec3::zeros())
        .map(in_front)
        .max()
        .unwrap_or(rays.len());
    let needed = if 2 * most > rays.len() {
        most
    } else {
        rays.len()
    };
    let behind = rays.len() - needed;
    let epipole = evidence
        .epipole_direction
        .filter(|e| e.norm() > 0.0)
        .map(|e| e.normalize());
    // With an epipole, the translation it shows decides among the candidates that put
    // most points in front: a virtual plane's three are reconstructions, and noise puts
    // one of little parallax behind the camera, which left only the other rotation
    // (bench/noise.py, 3 + 5 off the plane at σ = 1 px: 391 px off where the pose was right).
    if let Some(e) = epipole {
        let majority: Candidates = all
            .iter()
            .filter(|c| c.translation != Vec3::zeros() && 2 * in_front(c) > rays.len())
            .cloned()
            .collect();
        let (mut selected, mut gap) = best_of(&majority, &|c| epipole_score(c, &e));
        // The F the plane was built on knows the rotation too: where both translations
        // lie along the epipole (within 0.0002, the rotations 2.9 rad apart), the
        // candidate whose [b0]× R0 is that essential matrix.
        if let Some(essential) = evidence.essential.filter(|_| gap <= EPIPOLE_GAP) {
            (selected, gap) = best_of(&majority, &|c| essential_score(c, &essential));
        }
        if majority.len() > 1 && gap > EPIPOLE_GAP {
            return Ok(Decomposition {
                candidates: majority,
                selected,
                reason: SelectionReason::Epipole,
                ambiguous: false,
                behind: 0,
            });
        }
    }
    let candidates: Candidates = all
        .into_iter()
        .filter(|c| c.translation == Vec3::zeros() || in_front(c) == needed)
        .collect();
    if candidates.is_empty() {
        return Err(GeometryError::degenerate(
            "g0",
            "no decomposition puts the reference points in front of the desired camera: \
             check that G0 maps desired-image pixels to initial-image pixels and that k is right",
        ));
    }
    if candidates.len() == 1 {
        return Ok(Decomposition {
            candidates,
            selected: 0,
            reason: SelectionReason::Unique,
            ambiguous: false,
            behind,
        });
    }
    let hint = evidence
        .normal_hint
        .filter(|h| h.norm() > 0.0)
        .map(|h| h.normalize());
    let rank = |score: &dyn Fn(&Candidate) -> f64| best_of(&candidates, score);
    // An epipole is a measurement of the direction of b0: it decides when it tells the
    // candidates apart; the caller's rough normal next, then the optical axis.
    let by_epipole = epipole.map(|e| rank(&|c: &Candidate| epipole_score(c, &e)));
    let (reason, (selected, gap)) = match (by_epipole, hint) {
        (Some(r), _) if r.1 > EPIPOLE_GAP => (SelectionReason::Epipole, r),
        (_, Some(hint)) => (
            SelectionReason::NormalHint,
            rank(&|c: &Candidate| c.normal.dot(&hint)),
        ),
        (Some(r), None) => (SelectionReason::Epipole, r),
        (None, None) => (
            SelectionReason::ClosestToOpticalAxis,
            rank(&|c: &Candidate| c.normal.z),
        ),
    };
    let tie = gap <= TIE;
    let ambiguous = reason == SelectionReason::ClosestToOpticalAxis || tie;
    Ok(Decomposition {
        candidates,
        selected,
        reason,
        ambiguous,
        behind,
    })
}

/// The best of `candidates` by `score` (larger is better), the first of equals, and its
/// lead over the best of the others (−∞ with a single candidate).
fn best_of(candidates: &[Candidate], score: &dyn Fn(&Candidate) -> f64) -> (usize, f64) {
    let scores = candidates.iter().map(score).enumerate();
    let first_best = |best: Option<(usize, f64)>, (j, s): (usize, f64)| match best {
        Some((_, b)) if s.total_cmp(&b).is_le() => best,
        _ => Some((j, s)),
    };
    let (selected, best) = scores.clone().fold(None, first_best).unwrap_or((0, 0.0));
    let (_, runner_up) = scores
        .filter(|&(j, _)| j != selected)
        .fold(None, first_best)
        .unwrap_or((0, f64::NEG_INFINITY));
    (selected, best - runner_up)
}

/// |cos| of the angle between a candidate's translation and the epipole's direction `e`
/// (unit): the epipole is a measurement of b0's direction, up to sign.
fn epipole_score(c: &Candidate, e: &Vec3) -> f64 {
    let t = c.translation.norm();
    if t == 0.0 {
        0.0
    } else {
        c.translation.dot(e).abs() / t
    }
}

/// |cos| of the angle between a candidate's essential matrix [b0]× R0 and `essential`,
/// as 9-vectors: 1 where the candidate is the pose of that E.
fn essential_score(c: &Candidate, essential: &Mat3) -> f64 {
    let e = skew(&c.translation) * c.rotation;
    let norms = e.norm() * essential.norm();
    if norms > 0.0 {
        e.dot(essential).abs() / norms
    } else {
        0.0
    }
}

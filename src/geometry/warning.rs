//! What a plan tells its caller besides the plan: an enum that programs match on, with
//! the sentence a person reads.

use std::fmt;

/// A warning attached to a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warning {
    /// The rotation angle is π, or so near it that what G0 holds besides the rotation
    /// could reverse its direction: two geodesics are (as good as) equally short.
    HalfTurn,
    /// Several physically valid decompositions and nothing outside G0 to choose.
    AmbiguousDecomposition { candidates: usize },
    /// The points do not determine the fundamental matrix, so no epipole is taken from
    /// it: the homography of the points is the plane (β = 0).
    EpipoleUndetermined(Undetermined),
    /// No decomposition puts every reference point in front of the desired camera; the
    /// one planned puts all but these few (noise on points seen nearly edge-on).
    PointsBehindPlane { points: usize },
    /// Five matches with K: several relative poses fit them exactly with every point in
    /// front of both cameras, and the data cannot say which is the camera's.
    AmbiguousRelativePose { poses: usize },
}

/// Why the points do not determine F.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Undetermined {
    /// `plane_points` asked for a virtual plane, but the points show no parallax beyond
    /// their noise.
    NoParallax,
    /// Fewer than two points lie off the plane beyond the noise: a plane and one point
    /// leave a family of F.
    FewOffPlane { off_plane: usize },
    /// The 8-point system has more than one null direction.
    IllConditioned,
    /// Fewer than 8 matches, judged off one plane: too few for F.
    FewMatches { matches: usize },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::HalfTurn => f.write_str(
                "the rotation angle is π, or so near it that G0 does not say which way the \
                 camera turns (docs/MATH.md, \"Near a half-turn\"): two geodesics are as good as \
                 equally short; the one with the rotation vector reported is planned",
            ),
            Self::AmbiguousDecomposition { candidates } => write!(
                f,
                "{candidates} physically valid decompositions and nothing outside G0 to choose \
                 between them; give `normal_hint` or an epipole"
            ),
            Self::PointsBehindPlane { points } => write!(
                f,
                "no decomposition of G0 puts every reference point in front of the desired \
                 camera: the one planned puts all but {points} (a point seen nearly edge-on to \
                 the plane, moved by noise, or a mismatch: try `robust`)"
            ),
            Self::AmbiguousRelativePose { poses } => write!(
                f,
                "{poses} relative poses fit the 5 matches exactly with every point in front of \
                 both cameras; the one planned may not be the camera's: add a sixth match, or \
                 give `epipole`"
            ),
            Self::EpipoleUndetermined(why) => {
                f.write_str(match why {
                    Undetermined::NoParallax => {
                        "the points show no parallax beyond their noise (plane_evidence)"
                    }
                    Undetermined::FewOffPlane { .. } | Undetermined::FewMatches { .. } => "",
                    Undetermined::IllConditioned => {
                        "the points do not determine a fundamental matrix (nearly coplanar, \
                         or the camera only rotated)"
                    }
                })?;
                if let Undetermined::FewOffPlane { off_plane } = why {
                    write!(
                        f,
                        "only {off_plane} point(s) lie off the plane beyond the noise \
                         (plane_evidence); a fundamental matrix needs two"
                    )?;
                }
                if let Undetermined::FewMatches { matches } = why {
                    write!(
                        f,
                        "the {matches} matches lie off one plane beyond the noise assumed \
                         (plane_evidence: give the tracker's `noise_px`), but a fundamental \
                         matrix needs 8"
                    )?;
                }
                f.write_str(
                    ": no epipole is taken from F, the homography of all points is the plane \
                     (β = 0) and residual_px shows each point's misfit; give `epipole` to plan \
                     a virtual plane",
                )
            }
        }
    }
}

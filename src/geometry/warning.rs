//! What a plan tells its caller besides the plan: an enum that programs match on, with
//! the sentence a person reads.

use std::fmt;

/// A warning attached to a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warning {
    /// The rotation angle is π (within the tolerance): two geodesics are equally short.
    HalfTurn,
    /// Several physically valid decompositions and nothing outside G0 to choose.
    AmbiguousDecomposition { candidates: usize },
    /// `plane_points` asked for a virtual plane, but the points show no parallax beyond
    /// their noise: the fundamental matrix is not determined, the homography is used.
    EpipoleUndetermined,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::HalfTurn => f.write_str(
                "the rotation angle is π (within 1e-7): two geodesics are equally short; \
                 the one with the rotation vector reported is planned",
            ),
            Self::AmbiguousDecomposition { candidates } => write!(
                f,
                "{candidates} physically valid decompositions and nothing outside G0 to choose \
                 between them; give `normal_hint` or an epipole"
            ),
            Self::EpipoleUndetermined => f.write_str(
                "the points show no parallax beyond their noise (plane_evidence): the fundamental \
                 matrix is not determined, so no epipole is taken from it and the homography of \
                 all points is the plane; give `epipole` to plan a virtual plane",
            ),
        }
    }
}

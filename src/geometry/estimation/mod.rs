//! Estimation from matched points (docs/MATH.md, "Estimating from matched points"):
//! the homography ([`homography`]), the epipolar geometry — F and E — ([`epipolar`]),
//! the homography of a virtual plane ([`virtual_plane`]), the robust loops
//! ([`robust`]) on random-sample consensus ([`consensus`]) with the noise scale they
//! derive thresholds from ([`noise_scale`]), the plane-or-not test
//! ([`coplanarity`]) and the one Levenberg–Marquardt routine every refinement uses
//! ([`least_squares`]).
//!
//! Points are pixel coordinates; `desired` are x*ᵢ, `initial` are x0ᵢ, and every
//! homography maps desired to initial: x0 ∝ G x*.

pub mod consensus;
pub mod coplanarity;
pub mod eigen;
pub mod epipolar;
pub mod five_point;
pub mod homography;
pub mod least_squares;
pub mod linear;
pub mod lines;
pub mod noise_scale;
pub mod robust;
pub mod virtual_plane;

pub use epipolar::{epipole_of, fit_fundamental, fundamental_linear, sampson_distance};
pub use homography::{estimate_homography, homography_dlt, homography_sampson_squared};
pub use linear::{dehomogenize, transfer_error, Normalization, Point, DEGENERATE};
pub use lines::{estimate_homography_with_lines, LineMatch};
pub use robust::{InlierThreshold, RobustModel, RobustReport};
pub use virtual_plane::{plane_homography, plane_homography_of_fundamental};

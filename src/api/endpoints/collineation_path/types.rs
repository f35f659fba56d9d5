//! The wire types of /collineation-path.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::api::encode::{CborItems, WriteCbor};
use crate::api::wire::*;
use crate::geometry::path::collineation::PathSample;

/// POST /collineation-path.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"g0": [[1.02907148295, -0.408981197189, -3.25408642429], [0.492005321712, 0.889666052474, -88.3357367903], [0.000489787468433, 3.63637641446e-05, 1.05891407332]], "k": [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]], "normal_hint": [0, 0, 1], "samples": 3}))]
pub struct CollineationPathRequest {
    /// Initial collineation G0 (x0 ∝ G0 x*), any scale and sign.
    pub g0: Matrix3,
    /// Motion class; `auto` decides from G0.
    #[serde(default)]
    pub motion: MotionRequest,
    /// Intrinsics K (needed for `general`, gives `camera`).
    pub k: Option<Matrix3>,
    /// Number of evenly spaced samples on [0, 1], both ends included (default 11). Give
    /// at most one of `samples`, `times` and `times_s` (422 naming the second).
    #[schema(minimum = 2)]
    #[serde(default, deserialize_with = "optional_count")]
    pub samples: Option<u64>,
    /// Explicit sample times in [0, 1]. Not with `samples` or `times_s`.
    #[serde(default, deserialize_with = "optional_numbers")]
    pub times: Option<Vec<f64>>,
    /// Explicit sample times in seconds, in [0, `duration_s`] (needs `duration_s`). Not
    /// with `samples` or `times`.
    #[serde(default, deserialize_with = "optional_numbers")]
    pub times_s: Option<Vec<f64>>,
    /// Duration of the motion in seconds: adds `time_s`, rates become per second.
    #[serde(default, deserialize_with = "optional_number")]
    pub duration_s: Option<f64>,
    /// Rough normal n* of the plane in F*, to choose among decompositions.
    pub normal_hint: Option<Vector3>,
    /// The epipole in the initial image (homogeneous pixels, any scale), to choose among
    /// decompositions: the one whose K b0 points at it.
    pub epipole: Option<Vector3>,
    /// Relative tolerance of `auto` (default 1e-6).
    #[serde(default, deserialize_with = "optional_number")]
    pub tolerance: Option<f64>,
    /// Choose `duration_s` as the shortest that keeps the camera within these speeds
    /// (needs `k`; not with `duration_s`).
    pub limits: Option<SpeedLimitsWire>,
}

/// One sample of the collineation path.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PathSampleWire {
    pub t: f64,
    /// t · duration_s, when a duration is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub time_s: Option<f64>,
    /// q(t) = 3t² − 2t³.
    pub q: f64,
    /// G(t), in the scale where G(1) = I.
    pub g: Matrix3,
    /// dG/dt (per second when `duration_s` is given).
    pub g_dot: Matrix3,
}

/// Response of POST /collineation-path.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CollineationPathResponse {
    pub motion: Motion,
    /// λ with G0 = λ G(0).
    pub scale: f64,
    /// φ in radians (0 for translation).
    pub rotation_angle: f64,
    /// How far G0 is from its motion class (relative, 0 for exact input).
    pub fit_residual: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub decomposition: Option<DecompositionWire>,
    pub samples: Vec<PathSampleWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub camera: Option<Vec<CameraWire>>,
    /// With `limits`: the duration chosen and the limit that binds.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub limits: Option<TimedWire>,
    /// Things the caller should know (half-turn, ambiguous decomposition, …).
    pub warnings: Vec<String>,
}

impl PathSampleWire {
    /// A core sample as the answers write it, at t of a motion of `duration` s.
    pub fn at(s: &PathSample, duration: Option<f64>) -> Self {
        Self {
            t: s.t,
            time_s: duration.map(|d| s.t * d),
            q: s.q,
            g: Matrix3::from_core(&s.g),
            g_dot: Matrix3::from_core(&s.g_dot),
        }
    }
}

impl WriteCbor for PathSampleWire {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        w.times(4, self.t, self.time_s);
        w.key("q");
        w.f64(self.q);
        w.key("g");
        w.matrix(&self.g.0);
        w.key("g_dot");
        w.matrix(&self.g_dot.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::encode::write_cbor;

    fn same_bytes<T: WriteCbor + Serialize>(value: &T) {
        let (mut by_hand, mut by_serde) = (Vec::new(), Vec::new());
        let mut w = CborItems::new(&mut by_hand);
        value.write_cbor(&mut w);
        let hand = w.written();
        assert_eq!(hand, write_cbor(&mut by_serde, value));
        assert_eq!(by_hand, by_serde);
    }

    fn m(seed: f64) -> Matrix3 {
        Matrix3([
            [seed, -0.0, 1e-300],
            [f64::MAX, -seed, 0.1],
            [3.0, 4.0, 5.5],
        ])
    }

    #[test]
    fn the_items_are_written_as_minicbor_serde_writes_them() {
        for time_s in [None, Some(2.5)] {
            same_bytes(&PathSampleWire {
                t: 0.25,
                time_s,
                q: 0.15625,
                g: m(1.0),
                g_dot: m(-7.0),
            });
            same_bytes(&Some(CameraWire {
                t: 1.0,
                time_s,
                rotation: Vector3([0.1, -0.0, 3.0]),
                translation: Vector3([1.0, 2.0, -3.0]),
                centre: Vector3([0.0, 0.0, 1e10]),
            }));
            same_bytes(&None::<CameraWire>);
        }
    }

    #[test]
    fn a_non_finite_double_is_noted() {
        let mut out = Vec::new();
        let mut w = CborItems::new(&mut out);
        Some(CameraWire {
            t: 0.0,
            time_s: None,
            rotation: Vector3([f64::NAN, 0.0, 0.0]),
            translation: Vector3([0.0; 3]),
            centre: Vector3([0.0; 3]),
        })
        .write_cbor(&mut w);
        assert!(w.written().non_finite);
    }
}

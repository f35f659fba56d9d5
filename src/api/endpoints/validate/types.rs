//! The wire types of /validate.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::api::wire::*;

/// What /validate compared: the caller's points, or a grid of points of Π.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    Points,
    Grid,
}

/// POST /validate.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"g0": [[1.02907148295, -0.408981197189, -3.25408642429], [0.492005321712, 0.889666052474, -88.3357367903], [0.000489787468433, 3.63637641446e-05, 1.05891407332]], "k_hat": [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]], "samples": 11, "normal_hint": [0, 0, 1]}))]
pub struct ValidateRequest {
    pub g0: Option<Matrix3>,
    pub points: Option<Vec<PointPair>>,
    /// The calibration to assess.
    pub k_hat: Matrix3,
    /// Calibrations to compare with (default: fx, fy × 0.9 and × 1.1; principal point ± 5 %).
    pub references: Option<Vec<Matrix3>>,
    #[serde(default)]
    pub motion: MotionRequest,
    /// Number of evenly spaced samples on [0, 1], both ends included (default 11). Not
    /// with `times` (422 naming the second).
    #[schema(minimum = 2)]
    #[serde(default, deserialize_with = "optional_count")]
    pub samples: Option<u64>,
    /// Explicit sample times in [0, 1]. Not with `samples`.
    #[serde(default, deserialize_with = "optional_numbers")]
    pub times: Option<Vec<f64>>,
    /// Pixel deviation up to which the plan counts as invariant (default 1e-3).
    #[serde(default, deserialize_with = "optional_number")]
    pub tolerance_px: Option<f64>,
    /// Relative tolerance of `auto` (default 1e-6).
    #[serde(default, deserialize_with = "optional_number")]
    pub tolerance: Option<f64>,
    /// The caller's rough n* in F*, to choose between the decompositions of a general G0.
    pub normal_hint: Option<Vector3>,
}

/// One reference calibration.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ValidateCase {
    pub k: Matrix3,
    pub max_deviation_px: f64,
    pub max_deviation_g: f64,
    pub at_t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub error: Option<String>,
}

/// One verified assumption.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ValidateCheck {
    pub name: String,
    pub ok: bool,
    pub detail: String,
}

/// Response of POST /validate.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ValidateResponse {
    pub motion: Motion,
    pub invariant: bool,
    pub max_deviation_px: f64,
    pub max_deviation_g: f64,
    pub probe: ProbeKind,
    pub cases: Vec<ValidateCase>,
    pub checks: Vec<ValidateCheck>,
}

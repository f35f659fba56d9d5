//! Wire types of the HTTP contract (`docs/API.md`). Field names here are public:
//! add fields, never rename one. Requests refuse unknown fields.

use std::borrow::Cow;
use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, IgnoredAny, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
use utoipa::openapi::{Ref, RefOr, Schema};
use utoipa::{PartialSchema, ToSchema};

macro_rules! fixed_array_schema {
    ($ty:ident, $len:expr, $inner:expr, $desc:expr, $example:expr) => {
        impl PartialSchema for $ty {
            fn schema() -> RefOr<Schema> {
                ArrayBuilder::new()
                    .items($inner)
                    .min_items(Some($len))
                    .max_items(Some($len))
                    .description(Some($desc))
                    .examples([serde_json::json!($example)])
                    .into()
            }
        }
        impl ToSchema for $ty {
            fn name() -> Cow<'static, str> {
                Cow::Borrowed(stringify!($ty))
            }
        }
    };
}

fn number() -> ObjectBuilder {
    ObjectBuilder::new().schema_type(Type::Number)
}

/// `[T; N]` from a JSON array of exactly N elements.
///
/// serde's own `[T; N]` reads N elements and leaves any further ones to serde_json, which
/// calls them "trailing characters": a syntax error, so a point with three coordinates
/// was answered 400 "the body is not valid JSON" with no field. Here an array that is too
/// long is a schema error like one that is too short (422, naming the field and the
/// length found).
fn exact_array<'de, D, T, const N: usize>(deserializer: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    struct Exact<T, const N: usize>(PhantomData<T>);

    impl<'de, T, const N: usize> Visitor<'de> for Exact<T, N>
    where
        T: Deserialize<'de> + Copy + Default,
    {
        type Value = [T; N];

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "an array of length {N}")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
            let mut out = [T::default(); N];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(i, &self))?;
            }
            // The rest is counted for the message (the body limit bounds it).
            let mut len = N;
            while seq.next_element::<IgnoredAny>()?.is_some() {
                len += 1;
            }
            if len > N {
                return Err(de::Error::invalid_length(len, &self));
            }
            Ok(out)
        }
    }

    // As a sequence, not a tuple: a CBOR decoder checks a tuple's length before its
    // elements, and the fault named would differ from JSON's.
    deserializer.deserialize_seq(Exact::<T, N>(PhantomData))
}

/// `Deserialize` for a newtype around `[f64; N]`, through [`exact_array`] of [`Number`]s.
macro_rules! exact_array_deserialize {
    ($ty:ident) => {
        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                exact_array::<D, Number, _>(deserializer).map(|a| $ty(a.map(|n| n.0)))
            }
        }
    };
}

/// One row of a [`Matrix3`], three numbers exactly.
#[derive(Clone, Copy, Default)]
pub struct MatrixRow([f64; 3]);

exact_array_deserialize!(MatrixRow);

fixed_array_schema!(
    MatrixRow,
    3,
    number(),
    "one row of a 3 × 3 matrix",
    [0.0, 800.0, 240.0]
);

impl<'de> Deserialize<'de> for Matrix3 {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        exact_array::<D, MatrixRow, 3>(deserializer).map(|rows| Matrix3(rows.map(|r| r.0)))
    }
}

/// A 3 × 3 matrix, row-major: `[[a,b,c],[d,e,f],[g,h,i]]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Matrix3(pub [[f64; 3]; 3]);

/// Three [`MatrixRow`]s, by reference: generators that type fixed-length arrays as
/// tuples give `[[n, n, n], [n, n, n], [n, n, n]]`.
impl PartialSchema for Matrix3 {
    fn schema() -> RefOr<Schema> {
        ArrayBuilder::new()
            .items(Ref::from_schema_name(MatrixRow::name()))
            .min_items(Some(3))
            .max_items(Some(3))
            .description(Some("3 × 3 matrix, row-major, finite numbers"))
            .examples([serde_json::json!([
                [800.0, 0.0, 320.0],
                [0.0, 800.0, 240.0],
                [0.0, 0.0, 1.0]
            ])])
            .into()
    }
}

impl ToSchema for Matrix3 {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("Matrix3")
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        schemas.push((MatrixRow::name().into(), MatrixRow::schema()));
    }
}

/// A 3-vector: a homogeneous pixel point (epipole) or a direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Vector3(pub [f64; 3]);

exact_array_deserialize!(Vector3);

fixed_array_schema!(Vector3, 3, number(), "3-vector [x, y, z]", [0.0, 0.0, 1.0]);

/// A pixel position `[x, y]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Point2(pub [f64; 2]);

exact_array_deserialize!(Point2);

fixed_array_schema!(Point2, 2, number(), "pixel position [x, y]", [320.0, 240.0]);

/// A non-negative integer as JSON Schema has it: `3` or `3.0` (an integral number),
/// not `3.5` or `-1`.
#[derive(Clone, Copy, Default)]
struct Integral(u64);

impl<'de> Deserialize<'de> for Integral {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Whole;

        impl Visitor<'_> for Whole {
            type Value = Integral;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a non-negative integer")
            }

            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Integral, E> {
                Ok(Integral(v))
            }

            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Integral, E> {
                u64::try_from(v)
                    .map(Integral)
                    .map_err(|_| E::invalid_value(de::Unexpected::Signed(v), &self))
            }

            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Integral, E> {
                // Integral values up to 2⁵³, where every integer is still a double.
                if v.fract() == 0.0 && (0.0..=9_007_199_254_740_992.0).contains(&v) {
                    Ok(Integral(v as u64))
                } else {
                    Err(E::invalid_value(de::Unexpected::Float(v), &self))
                }
            }
        }

        deserializer.deserialize_any(Whole)
    }
}

/// A number as JSON Schema has it, an integer or not, whatever width its encoding
/// gives it (a CBOR client writes `1` as an integer, `0.5` as a float).
#[derive(Clone, Copy, Default)]
struct Number(f64);

impl<'de> Deserialize<'de> for Number {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct AnyNumber;

        impl Visitor<'_> for AnyNumber {
            type Value = Number;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }

            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Number, E> {
                Ok(Number(v))
            }

            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Number, E> {
                Ok(Number(v as f64))
            }

            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Number, E> {
                Ok(Number(v as f64))
            }
        }

        deserializer.deserialize_any(AnyNumber)
    }
}

/// A number field ([`Number`]).
fn any_number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Number::deserialize(deserializer).map(|n| n.0)
}

/// An optional number field ([`Number`]).
fn optional_number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<f64>, D::Error> {
    Option::<Number>::deserialize(deserializer).map(|v| v.map(|n| n.0))
}

/// An optional list of numbers ([`Number`]).
fn optional_numbers<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<Vec<f64>>, D::Error> {
    Option::<Vec<Number>>::deserialize(deserializer)
        .map(|v| v.map(|list| list.into_iter().map(|n| n.0).collect()))
}

/// An optional count (`samples`), integral floats included ([`Integral`]).
fn optional_count<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<u64>, D::Error> {
    Option::<Integral>::deserialize(deserializer).map(|v| v.map(|i| i.0))
}

/// Three point indices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Triple(pub [usize; 3]);

impl<'de> Deserialize<'de> for Triple {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let indices = exact_array::<D, Integral, 3>(deserializer)?;
        let index = |i: Integral| {
            usize::try_from(i.0)
                .map_err(|_| de::Error::invalid_value(de::Unexpected::Unsigned(i.0), &"an index"))
        };
        Ok(Triple([
            index(indices[0])?,
            index(indices[1])?,
            index(indices[2])?,
        ]))
    }
}

fixed_array_schema!(
    Triple,
    3,
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(0)),
    "three point indices",
    [0, 1, 2]
);

/// An image size `[width, height]` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ImageSize(pub [f64; 2]);

exact_array_deserialize!(ImageSize);

fixed_array_schema!(
    ImageSize,
    2,
    number(),
    "image size [width, height] in pixels",
    [640.0, 480.0]
);

/// The motion class asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MotionRequest {
    #[default]
    Auto,
    Rotation,
    Translation,
    General,
}

/// A motion class from its name, by hand rather than derived: serde_json refuses a value
/// of the wrong type for a derived enum (`"motion": 1`, `true`, `[]`) with a syntax error
/// ("expected value", so a 400 "not valid JSON" without a field). Here it is a schema
/// error naming the field (422), and `null` means "not given", as it does for every other
/// optional field.
impl<'de> Deserialize<'de> for MotionRequest {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        const NAMES: &[&str] = &["auto", "rotation", "translation", "general"];
        struct Name;

        impl Visitor<'_> for Name {
            type Value = MotionRequest;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("one of `auto`, `rotation`, `translation`, `general`")
            }

            fn visit_str<E: de::Error>(self, name: &str) -> Result<MotionRequest, E> {
                match name {
                    "auto" => Ok(MotionRequest::Auto),
                    "rotation" => Ok(MotionRequest::Rotation),
                    "translation" => Ok(MotionRequest::Translation),
                    "general" => Ok(MotionRequest::General),
                    other => Err(E::unknown_variant(other, NAMES)),
                }
            }

            fn visit_unit<E: de::Error>(self) -> Result<MotionRequest, E> {
                Ok(MotionRequest::default())
            }
        }

        deserializer.deserialize_any(Name)
    }
}

/// The motion class resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Motion {
    None,
    Rotation,
    Translation,
    General,
}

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

/// Speed limits, any subset, per second.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SpeedLimitsWire {
    /// Pixels per second, of every point (/feature-trajectories only).
    #[serde(default, deserialize_with = "optional_number")]
    pub max_pixel_speed: Option<f64>,
    /// Radians per second, of the camera's angular velocity (needs `k`).
    #[serde(default, deserialize_with = "optional_number")]
    pub max_rotation_speed: Option<f64>,
    /// Units of d* per second, of the camera's translation (needs `k`).
    #[serde(default, deserialize_with = "optional_number")]
    pub max_translation_speed: Option<f64>,
}

/// Which speed limit sets the duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BindingLimit {
    MaxPixelSpeed,
    MaxRotationSpeed,
    MaxTranslationSpeed,
}

/// The duration chosen under `limits`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct TimedWire {
    /// The shortest duration that keeps every limited speed within its limit, s.
    pub duration_s: f64,
    /// The limit that is reached (the others are not exceeded).
    pub binding: BindingLimit,
    /// Where (unit t) the binding speed reaches its limit.
    pub at_t: f64,
}

/// How the decomposition was chosen among its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DecompositionReason {
    /// Only one physically valid candidate.
    Unique,
    /// The candidate whose normal is closest to `normal_hint`.
    NormalHint,
    /// The candidate whose K̂ b0 points at the epipole.
    Epipole,
    /// Nothing outside G0 settles it: the normal closest to the optical axis.
    ClosestToOpticalAxis,
}

/// Where G0 came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum G0Source {
    Given,
    Estimated,
}

/// Where the epipole came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EpipoleSource {
    Given,
    Estimated,
    /// K̂ b0/d* of the decomposition.
    Decomposition,
}

/// The reference plane Π: given with G0, the target's own, or virtual (through three
/// points of a non-coplanar target).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlaneKind {
    Given,
    Coplanar,
    Virtual,
}

/// What /validate compared: the caller's points, or a grid of points of Π.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    Points,
    Grid,
}

/// One candidate decomposition (R0, b0/d*, n*).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CandidateWire {
    /// Rotation vector (axis · angle, radians) of R0.
    pub rotation: Vector3,
    /// b0/d*.
    pub translation: Vector3,
    /// n* (unit).
    pub normal: Vector3,
}

/// The decomposition of K̂⁻¹G0K̂ for a general motion.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct DecompositionWire {
    pub rotation: Vector3,
    pub translation: Vector3,
    pub normal: Vector3,
    /// True when more than one candidate remains and nothing settles the choice.
    pub ambiguous: bool,
    /// Index of the chosen candidate.
    pub selected: usize,
    pub reason: DecompositionReason,
    /// All physically valid candidates.
    pub candidates: Vec<CandidateWire>,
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

/// The planned camera pose at one sample, in F* and units of d*.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CameraWire {
    pub t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub time_s: Option<f64>,
    /// Rotation vector of R(t).
    pub rotation: Vector3,
    /// b(t)/d*.
    pub translation: Vector3,
    /// Camera centre −R(t)ᵀ b(t)/d*.
    pub centre: Vector3,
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

/// A matched point.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointPair {
    /// Position in the initial image.
    pub initial: Point2,
    /// Position in the desired image.
    pub desired: Point2,
}

/// Robust estimation.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Robust {
    /// Inlier threshold on the transfer error in the initial image (px). Without it the
    /// threshold comes from the noise the matches show (≥ 8 points; docs/MATH.md,
    /// "Outliers").
    #[serde(default, deserialize_with = "optional_number")]
    #[schema(nullable = false)]
    pub threshold_px: Option<f64>,
}

/// What robust estimation used.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct RobustWire {
    /// The inlier threshold of the model whose inliers were taken (px): the caller's, or
    /// the 99.9 % radius at σ̂ of its Sampson error (3.72 σ̂ for the homography, 3.29 σ̂
    /// for F).
    pub threshold_px: f64,
    /// σ̂ by least quantile of squares, when the threshold came from it (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub noise_px: Option<f64>,
    /// Matches that repeat an earlier one exactly, both positions (a detector's keypoint
    /// at one position with several orientations): merged into it for the estimation,
    /// each still with its own entry in `inliers`, `beta` and the samples, that of its
    /// original. Duplicates with different partners are kept, and judged as any match.
    pub duplicates_merged: usize,
}

/// POST /feature-trajectories.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"points": [{"initial": [98.384115, 85.092257], "desired": [160.0, 120.0]}, {"initial": [227.023638, 144.151223], "desired": [320.0, 120.0]}, {"initial": [340.134584, 196.080951], "desired": [480.0, 120.0]}, {"initial": [12.312654, 270.056258], "desired": [160.0, 360.0]}, {"initial": [145.527932, 316.899173], "desired": [320.0, 360.0]}, {"initial": [262.769645, 358.125252], "desired": [480.0, 360.0]}], "k": [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]], "normal_hint": [0, 0, 1], "samples": 3, "image_size": [640, 480]}))]
pub struct FeatureTrajectoriesRequest {
    /// Matched points (at least 4).
    pub points: Vec<PointPair>,
    /// G0; estimated from the points when absent.
    pub g0: Option<Matrix3>,
    /// Epipole in the initial image (homogeneous).
    pub epipole: Option<Vector3>,
    pub k: Option<Matrix3>,
    #[serde(default)]
    pub motion: MotionRequest,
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
    #[serde(default, deserialize_with = "optional_number")]
    pub duration_s: Option<f64>,
    pub normal_hint: Option<Vector3>,
    #[serde(default, deserialize_with = "optional_number")]
    pub tolerance: Option<f64>,
    /// `[width, height]`: adds `visibility`.
    pub image_size: Option<ImageSize>,
    /// Three indices of points that define a virtual plane.
    pub plane_points: Option<Triple>,
    /// Estimate with MSAC and flag outliers.
    pub robust: Option<Robust>,
    /// Pixel tolerance under which one homography fits every point: overrides the test of
    /// plane or not (`plane_evidence`).
    #[serde(default, deserialize_with = "optional_number")]
    pub coplanar_tolerance_px: Option<f64>,
    /// The image noise of the matches, σ px in each coordinate (the tracker's or
    /// detector's): plane or not is then a χ² test at σ at every n ≥ 5, and `robust: {}`
    /// takes its thresholds from it at any n. Without it, the noise is estimated from ≥ 10
    /// matches, and 1 px is assumed for 5–9.
    #[serde(default, deserialize_with = "optional_number")]
    pub noise_px: Option<f64>,
    /// Keep every inlier point `margin_px` inside the image and in front of the camera for
    /// every t: the optimal path when it does, else a constrained one (needs `image_size`, `k`).
    pub keep_in_view: Option<KeepInView>,
    /// Choose `duration_s` as the shortest that keeps the points and the camera within
    /// these speeds (not with `duration_s`).
    pub limits: Option<SpeedLimitsWire>,
    /// Add the first-order covariance of every sᵢ*(t) and the 1σ of the camera pose, from
    /// the image noise (`noise_px`, or the noise ≥ 10 estimated points show; at most
    /// 20,000 point-samples, samples × points).
    #[serde(default)]
    pub uncertainty: bool,
}

/// One sample of the feature trajectories (schema; serialized from flat storage).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FeatureSampleWire {
    pub t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub time_s: Option<f64>,
    /// sᵢ*(t) per point.
    pub points: Vec<Point2>,
    /// dsᵢ*/dt per point (per second when `duration_s` is given).
    pub velocities: Vec<Point2>,
    /// Zᵢ(t)/Z*ᵢ per point: the depth of each point relative to its depth in the desired
    /// view, known without a model (an image-based controller's interaction matrix needs it).
    pub depth_ratios: Vec<f64>,
}

/// A point leaving the image.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ExitWire {
    pub point: usize,
    /// First sample time at which it is outside.
    pub t: f64,
}

/// Whether the points stay in the image.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VisibilityWire {
    pub inside: bool,
    pub min_margin_px: f64,
    pub exits: Vec<ExitWire>,
}

/// The test of plane-or-not on the matches (docs/MATH.md, "Plane or not").
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PlaneEvidenceWire {
    /// Which test decided (docs/MATH.md, "Plane or not").
    pub test: PlaneTestWire,
    /// The image noise: σ̂ the matches show (`fisher`), or σ the test assumed (`noise_px`,
    /// or 1 px by default) (px).
    pub noise_px: f64,
    /// RMS Sampson error of the homography of all points (px).
    pub homography_rms_px: f64,
    /// RMS Sampson error of the fundamental matrix (px), when the test fitted one.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub fundamental_rms_px: Option<f64>,
    /// The test statistic (Fisher's T, or RSS_H / σ²) and its critical value at the 0.1 %
    /// level.
    pub statistic: f64,
    pub critical: f64,
    /// statistic ≤ critical: one homography explains the matches within their noise.
    pub coplanar: bool,
}

/// The test of plane or not: Fisher's F of the homography against the fundamental matrix
/// with the noise estimated from the matches (≥ 10), or χ² of the homography's errors at
/// the caller's `noise_px` (`chi_square`) or at 1 px (`chi_square_default`, 5–9 matches).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlaneTestWire {
    Fisher,
    ChiSquare,
    ChiSquareDefault,
}

/// The first-order uncertainty of the plan (docs/MATH.md, "Uncertainty").
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct UncertaintyWire {
    /// The image noise propagated, σ̂ (px): `plane_evidence.noise_px`.
    pub noise_px: f64,
    /// Per sample, per point: the 2 × 2 covariance of sᵢ*(t) as [σxx, σxy, σyy] (px²).
    pub covariances: Vec<Vec<[f64; 3]>>,
    /// Per sample, with a decomposition: the 1σ of the rotation vector (rad) and of b/d*.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub camera_sigma: Option<Vec<[f64; 2]>>,
}

/// Keep every point in view (needs `image_size` and `k`).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct KeepInView {
    /// Pixels every point keeps from the image border, for every t (≥ 0).
    #[serde(deserialize_with = "any_number")]
    pub margin_px: f64,
}

/// What the constrained planner did.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ConstraintWire {
    /// False: the optimal path keeps every point in view and is returned unchanged.
    pub active: bool,
    /// J = ∫ ‖r̈‖² + ‖b̈/d*‖² dt of the returned path.
    pub cost: f64,
    /// J of the optimal path.
    pub optimal_cost: f64,
    /// cost / optimal_cost (≥ 1).
    pub cost_ratio: f64,
    /// The smallest distance of a point to the border over every t in [0, 1], certified.
    pub min_margin_px: f64,
    /// The smallest depth ratio Zᵢ/Z*ᵢ over every t.
    pub min_depth_ratio: f64,
    /// Iterations of the planner (0 when inactive).
    pub iterations: usize,
}

/// Response of POST /feature-trajectories.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeatureTrajectoriesResponse {
    pub motion: Motion,
    /// The collineation used, in the scale where G(1) = I.
    pub g0: Matrix3,
    pub g0_source: G0Source,
    pub plane: PlaneKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub plane_points: Option<Triple>,
    /// How plane-or-not was decided (estimated points, no `coplanar_tolerance_px`): from
    /// the noise ≥ 10 matches show, or at `noise_px` (1 px by default for 5–9).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub plane_evidence: Option<PlaneEvidenceWire>,
    /// What robust estimation used, when `robust` was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub robust: Option<RobustWire>,
    /// λ with G0 = λ G(0), G0 the given or estimated collineation (an estimate has an arbitrary scale).
    pub scale: f64,
    /// e0 (null for pure rotation).
    #[schema(required = true)]
    pub epipole: Option<Vector3>,
    /// Null without an epipole.
    #[schema(required = true)]
    pub epipole_source: Option<EpipoleSource>,
    pub beta: Vec<f64>,
    pub residual_px: Vec<f64>,
    pub inliers: Vec<bool>,
    #[schema(value_type = Vec<FeatureSampleWire>)]
    pub samples: FeatureSamples,
    /// The camera pose at every sample, when there is a decomposition (K given).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub camera: Option<Vec<CameraWire>>,
    /// With `keep_in_view`: whether the path had to leave the optimal one, and its cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub constraint: Option<ConstraintWire>,
    /// With `limits`: the duration chosen and the limit that binds.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub limits: Option<TimedWire>,
    /// With `uncertainty: true`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub uncertainty: Option<UncertaintyWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub visibility: Option<VisibilityWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub decomposition: Option<DecompositionWire>,
    pub warnings: Vec<String>,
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

/// One field at fault.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    pub field: String,
    pub message: String,
}

/// RFC 9457 problem details.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldError>,
}

/// The problem+json answers every planning endpoint can give besides its own 422, for
/// the OpenAPI document (one list instead of one per handler).
#[derive(utoipa::IntoResponses)]
#[allow(dead_code)] // a documentation type: never built, only its `responses()` is read
pub enum PlanningProblems {
    #[response(
        status = 400,
        description = "Malformed JSON",
        content_type = "application/problem+json"
    )]
    Malformed(Problem),
    #[response(
        status = 401,
        description = "Missing or wrong bearer token",
        content_type = "application/problem+json"
    )]
    Unauthorized(Problem),
    #[response(
        status = 406,
        description = "Unacceptable `Accept`",
        content_type = "application/problem+json"
    )]
    NotAcceptable(Problem),
    #[response(
        status = 413,
        description = "Body too large",
        content_type = "application/problem+json"
    )]
    TooLarge(Problem),
    #[response(
        status = 415,
        description = "Not JSON (Content-Type), or compressed (Content-Encoding)",
        content_type = "application/problem+json"
    )]
    NotJson(Problem),
    #[response(
        status = 503,
        description = "Overloaded or timed out (see Retry-After)",
        content_type = "application/problem+json"
    )]
    Unavailable(Problem),
}

/// GET /healthz, /readyz.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Health {
    pub status: String,
}

/// The sampled trajectories in flat storage, serialized as `[FeatureSampleWire, …]`
/// without building a tree of per-sample vectors.
#[derive(Debug, Clone, Default)]
pub struct FeatureSamples {
    pub times: Vec<f64>,
    pub duration_s: Option<f64>,
    pub point_count: usize,
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub depth_ratios: Vec<f64>,
}

/// One sample of [`FeatureSamples`] as it is written: a [`FeatureSampleWire`] that
/// borrows its points.
#[derive(Serialize)]
pub struct SampleView<'a> {
    pub t: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    pub points: &'a [[f64; 2]],
    pub velocities: &'a [[f64; 2]],
    pub depth_ratios: &'a [f64],
}

impl Serialize for FeatureSamples {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = serializer.serialize_seq(Some(self.times.len()))?;
        for k in 0..self.times.len() {
            seq.serialize_element(&self.view(k))?;
        }
        seq.end()
    }
}

impl FeatureSamples {
    /// Sample `k` as it is written.
    pub fn view(&self, k: usize) -> SampleView<'_> {
        let (n, t) = (self.point_count, self.times[k]);
        SampleView {
            t,
            time_s: self.duration_s.map(|d| t * d),
            points: &self.points[k * n..(k + 1) * n],
            velocities: &self.velocities[k * n..(k + 1) * n],
            depth_ratios: &self.depth_ratios[k * n..(k + 1) * n],
        }
    }
}

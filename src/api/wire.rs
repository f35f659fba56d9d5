//! The wire primitives every endpoint shares (`docs/API.md`): numbers, matrices,
//! vectors, points, the motion class, speed limits, the decomposition, the camera pose,
//! problems; and their mapping to and from the core's. Field names are public: add
//! fields, never rename one. Requests refuse unknown fields.

use std::borrow::Cow;
use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, IgnoredAny, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
use utoipa::openapi::{Ref, RefOr, Schema};
use utoipa::{PartialSchema, ToSchema};

use super::encode::{CborItems, WriteCbor};
use crate::geometry::estimation::Point;
use crate::geometry::linalg::{Mat3, PointArray, Vec3};
use crate::geometry::path::collineation::{self as core, CameraPose};
use crate::geometry::path::decomposition::{Decomposition, SelectionReason};
use crate::geometry::path::speed::{Binding, SpeedLimits, Timed};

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

/// A number field (`Number`).
pub fn any_number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Number::deserialize(deserializer).map(|n| n.0)
}

/// An optional number field (`Number`).
pub fn optional_number<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<f64>, D::Error> {
    Option::<Number>::deserialize(deserializer).map(|v| v.map(|n| n.0))
}

/// An optional list of numbers (`Number`).
pub fn optional_numbers<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<Vec<f64>>, D::Error> {
    Option::<Vec<Number>>::deserialize(deserializer)
        .map(|v| v.map(|list| list.into_iter().map(|n| n.0).collect()))
}

/// An optional count (`samples`), integral floats included (`Integral`).
pub fn optional_count<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<u64>, D::Error> {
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
    /// The candidate whose K̂ b0 points at the epipole; where two do, for a virtual plane
    /// built on the data's F, the one whose pose is F's.
    Epipole,
    /// Nothing outside G0 settles it: the normal closest to the optical axis.
    ClosestToOpticalAxis,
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

/// A matched point.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointPair {
    /// Position in the initial image.
    pub initial: Point2,
    /// Position in the desired image.
    pub desired: Point2,
}

impl WriteCbor for CameraWire {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        w.times(4, self.t, self.time_s);
        w.key("rotation");
        w.vector(&self.rotation.0);
        w.key("translation");
        w.vector(&self.translation.0);
        w.key("centre");
        w.vector(&self.centre.0);
    }
}

// The mapping of the shared primitives to and from the core's.

impl Matrix3 {
    pub fn core(&self) -> Mat3 {
        Mat3::from_row_slice(&self.0.concat())
    }

    pub fn from_core(m: &Mat3) -> Self {
        Self([
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ])
    }
}

impl Vector3 {
    pub fn from_core(v: &Vec3) -> Self {
        Self([v.x, v.y, v.z])
    }
}

impl From<MotionRequest> for core::MotionRequest {
    fn from(m: MotionRequest) -> Self {
        match m {
            MotionRequest::Auto => Self::Auto,
            MotionRequest::Rotation => Self::Rotation,
            MotionRequest::Translation => Self::Translation,
            MotionRequest::General => Self::General,
        }
    }
}

impl From<core::Motion> for Motion {
    fn from(m: core::Motion) -> Self {
        match m {
            core::Motion::None => Self::None,
            core::Motion::Rotation => Self::Rotation,
            core::Motion::Translation => Self::Translation,
            core::Motion::General => Self::General,
        }
    }
}

impl From<SpeedLimitsWire> for SpeedLimits {
    fn from(w: SpeedLimitsWire) -> Self {
        Self {
            pixel: w.max_pixel_speed,
            rotation: w.max_rotation_speed,
            translation: w.max_translation_speed,
        }
    }
}

impl From<Timed> for TimedWire {
    fn from(t: Timed) -> Self {
        Self {
            duration_s: t.duration_s,
            binding: match t.binding {
                Binding::Pixel => BindingLimit::MaxPixelSpeed,
                Binding::Rotation => BindingLimit::MaxRotationSpeed,
                Binding::Translation => BindingLimit::MaxTranslationSpeed,
            },
            at_t: t.at_t,
        }
    }
}

impl From<&Decomposition> for DecompositionWire {
    fn from(d: &Decomposition) -> Self {
        let c = d.chosen();
        Self {
            rotation: Vector3::from_core(&c.rotation_vector),
            translation: Vector3::from_core(&c.translation),
            normal: Vector3::from_core(&c.normal),
            ambiguous: d.ambiguous,
            selected: d.selected,
            reason: match d.reason {
                SelectionReason::Unique => DecompositionReason::Unique,
                SelectionReason::NormalHint => DecompositionReason::NormalHint,
                SelectionReason::Epipole => DecompositionReason::Epipole,
                SelectionReason::ClosestToOpticalAxis => DecompositionReason::ClosestToOpticalAxis,
            },
            candidates: d
                .candidates
                .iter()
                .map(|c| CandidateWire {
                    rotation: Vector3::from_core(&c.rotation_vector),
                    translation: Vector3::from_core(&c.translation),
                    normal: Vector3::from_core(&c.normal),
                })
                .collect(),
        }
    }
}

impl CameraWire {
    /// The pose at t as the answers write it.
    pub fn at(t: f64, duration: Option<f64>, p: &CameraPose) -> Self {
        Self {
            t,
            time_s: duration.map(|d| t * d),
            rotation: Vector3::from_core(&p.rotation),
            translation: Vector3::from_core(&p.translation),
            centre: Vector3::from_core(&p.centre),
        }
    }
}

/// The request's points as the core's, initial and desired apart (on the stack for up to
/// [`INLINE_POINTS`](crate::geometry::linalg::INLINE_POINTS) points).
pub fn points_of(points: &[PointPair]) -> (PointArray<Point>, PointArray<Point>) {
    let initial = points
        .iter()
        .map(|p| Point::new(p.initial.0[0], p.initial.0[1]))
        .collect();
    let desired = points
        .iter()
        .map(|p| Point::new(p.desired.0[0], p.desired.0[1]))
        .collect();
    (initial, desired)
}

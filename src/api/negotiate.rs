//! Content negotiation: JSON (default), `image/svg+xml`, `text/csv` and
//! `application/cbor`, and the responses of each.

use std::convert::Infallible;

use axum::body::Body;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::errors::ApiError;
use super::handlers::{FeatureAnswer, PathAnswer};
use super::render;
use super::stream::{write_cbor, Rows, Spliced, Syntax, Written};

/// The representation chosen for a response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    Json,
    Svg,
    Csv,
    Cbor,
}

impl Representation {
    fn media(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Svg => "image/svg+xml",
            Self::Csv => "text/csv",
            Self::Cbor => "application/cbor",
        }
    }
}

/// The request's `Accept` header values, taken without copying the rest of the header
/// map (one value, the usual case, needs no allocation).
#[derive(Debug, Clone, Default)]
pub struct Accept {
    first: Option<HeaderValue>,
    rest: Vec<HeaderValue>,
}

impl Accept {
    pub fn from_headers(headers: &HeaderMap) -> Self {
        let mut values = headers.get_all(header::ACCEPT).iter().cloned();
        Self {
            first: values.next(),
            rest: values.collect(),
        }
    }

    /// Every media range, in order.
    fn ranges(&self) -> impl Iterator<Item = &str> {
        self.first
            .iter()
            .chain(&self.rest)
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .map(str::trim)
            .filter(|s| !s.is_empty())
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Accept {
    type Rejection = Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Infallible> {
        Ok(Self::from_headers(&parts.headers))
    }
}

/// The q-value of `media` under `accept`: that of the most specific media range that
/// matches it (RFC 9110 §12.5.1: `text/csv` over `text/*` over `*/*`), or none when no
/// range matches. A range whose q is not a number in [0, 1] is ignored.
fn q_of(accept: &Accept, media: &str) -> Option<f32> {
    let (kind, _) = media.split_once('/')?;
    let mut best: Option<(u8, f32)> = None;
    for range in accept.ranges() {
        let mut parts = range.split(';');
        let pattern = parts.next().unwrap_or("").trim();
        let q = match parts.find_map(|p| {
            let (name, value) = p.split_once('=')?;
            name.trim().eq_ignore_ascii_case("q").then(|| value.trim())
        }) {
            None => 1.0,
            Some(v) => match v.parse::<f32>() {
                Ok(q) if (0.0..=1.0).contains(&q) => q,
                _ => continue,
            },
        };
        let specificity = if pattern.eq_ignore_ascii_case(media) {
            3
        } else if pattern
            .strip_suffix("/*")
            .is_some_and(|k| k.eq_ignore_ascii_case(kind))
        {
            2
        } else if pattern == "*/*" {
            1
        } else {
            continue;
        };
        if best.is_none_or(|(s, _)| specificity > s) {
            best = Some((specificity, q));
        }
    }
    best.map(|(_, q)| q)
}

/// The representation of `offered` that `accept` prefers: the highest q above 0, the
/// first offered among equals (and when there is no `Accept`).
fn choose_from(accept: &Accept, offered: &[Representation]) -> Result<Representation, ApiError> {
    if accept.ranges().next().is_none() {
        return Ok(offered[0]);
    }
    let mut best: Option<(f32, Representation)> = None;
    for &r in offered {
        if let Some(q) = q_of(accept, r.media()).filter(|q| *q > 0.0) {
            if best.is_none_or(|(b, _)| q > b) {
                best = Some((q, r));
            }
        }
    }
    best.map(|(_, r)| r).ok_or_else(|| {
        let offered_list: Vec<&str> = offered.iter().map(|r| r.media()).collect();
        ApiError::not_acceptable(&offered_list.join(", "))
    })
}

/// JSON, CSV, and SVG when `svg` is possible for this request.
pub fn choose(accept: &Accept, svg: bool) -> Result<Representation, ApiError> {
    let offered: &[Representation] = if svg {
        &[
            Representation::Json,
            Representation::Svg,
            Representation::Csv,
            Representation::Cbor,
        ]
    } else {
        &[
            Representation::Json,
            Representation::Csv,
            Representation::Cbor,
        ]
    };
    choose_from(accept, offered).map_err(|mut e| {
        if !svg {
            e.detail.push_str(
                " (an SVG of /collineation-path needs `k`: it draws the camera path in F*)",
            );
        }
        e
    })
}

/// JSON or CBOR (/validate, whose answer is no picture or table).
pub fn choose_data(accept: &Accept) -> Result<Syntax, ApiError> {
    match choose_from(accept, &[Representation::Json, Representation::Cbor])? {
        Representation::Cbor => Ok(Syntax::Cbor),
        _ => Ok(Syntax::Json),
    }
}

fn with_type(body: Vec<u8>, media: &'static str) -> Response {
    with_body_type(Body::from(body), media)
}

fn with_body_type(body: Body, media: &'static str) -> Response {
    let mut r = (StatusCode::OK, body).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    r
}

/// −0.0 as 0.0, every other value unchanged (−0.0 + 0.0 is +0.0). The sign of a zero
/// is an accident of the arithmetic (Ġ of a motion `none` is −0.0 inside (0, 1)); JSON
/// does not tell the two apart, and a client comparing responses as text expects `0`.
/// Every representation (JSON here, CSV in `render.rs`) writes its numbers through it.
pub(crate) fn unsigned_zero(v: f64) -> f64 {
    v + 0.0
}

/// serde_json's compact output, but for −0.0, written `0.0` ([`unsigned_zero`]).
pub(crate) struct Compact;

impl serde_json::ser::Formatter for Compact {
    fn write_f64<W: ?Sized + std::io::Write>(
        &mut self,
        writer: &mut W,
        value: f64,
    ) -> std::io::Result<()> {
        serde_json::ser::CompactFormatter.write_f64(writer, unsigned_zero(value))
    }
}

/// Serialize straight to bytes (no intermediate `serde_json::Value`).
pub fn json<T: Serialize>(body: &T) -> Response {
    json_sized(body, 1024)
}

/// [`json`] into a buffer of `capacity` bytes, so that a large response is written
/// once instead of being reallocated and copied each time the buffer doubles.
pub fn json_sized<T: Serialize>(body: &T, capacity: usize) -> Response {
    let mut bytes = Vec::with_capacity(capacity);
    match body.serialize(&mut serde_json::Serializer::with_formatter(
        &mut bytes, Compact,
    )) {
        Ok(()) => with_type(bytes, "application/json"),
        Err(e) => ApiError::field("body", format!("the response could not be serialized: {e}"))
            .into_response(),
    }
}

/// A spliced answer (`api/stream.rs`) as a body written piece by piece as the socket
/// takes it.
pub fn streamed<F>(syntax: Syntax, answer: Spliced<F>) -> Response
where
    F: FnMut(usize, usize, &mut Vec<u8>) -> Written + Send + 'static,
{
    with_body_type(answer.into_body(), syntax_media(syntax))
}

/// An answer already written in `syntax`.
pub fn answer_bytes(syntax: Syntax, bytes: Vec<u8>) -> Response {
    with_type(bytes, syntax_media(syntax))
}

fn syntax_media(syntax: Syntax) -> &'static str {
    match syntax {
        Syntax::Json => Representation::Json.media(),
        Syntax::Cbor => Representation::Cbor.media(),
    }
}

/// A whole answer in JSON or CBOR (/validate), 422 naming `field` when a number of it
/// would not be finite.
pub fn whole<T: Serialize>(syntax: Syntax, body: &T, field: &str) -> Result<Response, ApiError> {
    match syntax {
        Syntax::Json => Ok(json(body)),
        Syntax::Cbor => {
            let mut bytes = Vec::with_capacity(1024);
            if write_cbor(&mut bytes, body).non_finite {
                return Err(ApiError::field(
                    field,
                    "the answer leaves the range of finite numbers for this input",
                ));
            }
            Ok(answer_bytes(Syntax::Cbor, bytes))
        }
    }
}

const CSV: &str = "text/csv; charset=utf-8";

/// A whole table.
pub fn table(csv: String) -> Response {
    with_type(csv.into_bytes(), CSV)
}

/// A table written piece by piece as the socket takes it.
pub fn streamed_table<F>(rows: Rows<F>) -> Response
where
    F: FnMut(usize, &mut String) + Send + 'static,
{
    with_body_type(rows.into_body(), CSV)
}

/// A picture is drawn whole, so it has a size cap instead of being streamed.
fn picture_fits(point_samples: usize) -> Result<(), ApiError> {
    if point_samples > render::MAX_PICTURE_POINT_SAMPLES {
        return Err(ApiError::field(
            "samples",
            format!(
                "a picture draws at most {} point-samples (samples × points), this one would \
                 draw {point_samples}: ask for fewer samples, or for JSON, CBOR or CSV",
                render::MAX_PICTURE_POINT_SAMPLES
            ),
        ));
    }
    Ok(())
}

pub fn render_path(
    repr: Representation,
    answer: PathAnswer,
    streamed: bool,
) -> Result<Response, ApiError> {
    Ok(match repr {
        Representation::Json => answer.serialized(Syntax::Json, streamed)?,
        Representation::Cbor => answer.serialized(Syntax::Cbor, streamed)?,
        Representation::Csv => answer.csv(streamed)?,
        Representation::Svg => {
            picture_fits(answer.point_samples())?;
            with_type(
                render::camera_svg(&answer.response()?).into_bytes(),
                "image/svg+xml",
            )
        }
    })
}

pub fn render_features(
    repr: Representation,
    answer: FeatureAnswer,
    streamed: bool,
) -> Result<Response, ApiError> {
    Ok(match repr {
        Representation::Json => answer.serialized(Syntax::Json, streamed)?,
        Representation::Cbor => answer.serialized(Syntax::Cbor, streamed)?,
        Representation::Csv => answer.csv(streamed)?,
        Representation::Svg => {
            picture_fits(answer.point_samples())?;
            let svg = render::trajectories_svg(
                &answer.response()?,
                answer.image_size(),
                &answer.overlay()?,
            );
            with_type(svg.into_bytes(), "image/svg+xml")
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(accept: &str) -> Accept {
        let mut m = HeaderMap::new();
        m.insert(header::ACCEPT, HeaderValue::from_str(accept).unwrap());
        Accept::from_headers(&m)
    }

    #[test]
    fn negotiation() {
        assert_eq!(
            choose(&Accept::default(), true).unwrap(),
            Representation::Json
        );
        assert_eq!(choose(&h("*/*"), true).unwrap(), Representation::Json);
        assert_eq!(
            choose(&h("image/svg+xml"), true).unwrap(),
            Representation::Svg
        );
        assert_eq!(
            choose(&h("text/csv, application/json;q=0.5"), true).unwrap(),
            Representation::Csv
        );
        assert_eq!(choose(&h("text/*"), true).unwrap(), Representation::Csv);
        assert_eq!(
            choose(&h("image/*, */*;q=0.1"), true).unwrap(),
            Representation::Svg
        );
        assert!(choose(&h("image/png"), true).is_err());
        assert!(choose(&h("image/svg+xml"), false).is_err());
        assert!(choose(&h("application/json;q=0"), true).is_err());
    }

    #[test]
    fn the_most_specific_range_decides_and_q_0_refuses() {
        assert!(choose(&h("text/*;q=0.9, text/csv;q=0"), true).is_err());
        assert_eq!(
            choose(&h("*/*;q=0.1, text/csv;q=0"), true).unwrap(),
            Representation::Json
        );
        assert_eq!(
            choose(&h("text/csv;q=0.2, */*;q=0.9"), true).unwrap(),
            Representation::Json,
            "*/* gives JSON 0.9; the specific range gives CSV only 0.2"
        );
        assert_eq!(
            choose(&h("text/csv;q=1, */*;q=0"), true).unwrap(),
            Representation::Csv
        );
        assert_eq!(
            choose(&h("image/svg+xml;q=0.5, text/csv;q=0.5"), true).unwrap(),
            Representation::Svg,
            "among equals, the first offered"
        );
        assert_eq!(
            choose(&h("text/csv;q=banana, application/json"), true).unwrap(),
            Representation::Json,
            "a range with a malformed q is ignored"
        );
    }

    #[test]
    fn accept_headers_are_combined() {
        let mut m = HeaderMap::new();
        m.append(
            header::ACCEPT,
            HeaderValue::from_static("application/json;q=0.2"),
        );
        m.append(header::ACCEPT, HeaderValue::from_static("text/csv"));
        let accept = Accept::from_headers(&m);
        assert_eq!(choose(&accept, true).unwrap(), Representation::Csv);
        assert_eq!(choose(&h("TEXT/CSV"), true).unwrap(), Representation::Csv);
        assert_eq!(choose(&h("Image/*"), true).unwrap(), Representation::Svg);
    }

    #[tokio::test]
    async fn json_writes_negative_zero_as_zero_and_every_other_number_as_serde_json_does() {
        let values = [
            -0.0,
            0.0,
            -2.5e-300,
            1.0 / 3.0,
            -7.0,
            f64::MIN_POSITIVE,
            f64::NAN,
        ];
        let r = json_sized(&values, 16);
        assert_eq!(r.headers()[header::CONTENT_TYPE], "application/json");
        let body = axum::body::to_bytes(r.into_body(), 1 << 16).await.unwrap();
        let plain = serde_json::to_string(&values[1..]).unwrap();
        assert_eq!(
            std::str::from_utf8(&body).unwrap(),
            format!("[0.0,{}", &plain[1..])
        );
        assert!(
            plain.contains("-2.5e-300") && plain.ends_with(",null]"),
            "{plain}"
        );
    }
}

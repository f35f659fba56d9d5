//! Content negotiation: which representation of an answer a request's `Accept` asks for
//! — JSON (default), `image/svg+xml`, `text/csv` or `application/cbor`.

use std::convert::Infallible;

use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, HeaderValue};

use super::encode::Syntax;
use super::errors::ApiError;

/// The representation chosen for a response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    Json,
    Svg,
    Csv,
    Cbor,
}

impl Representation {
    pub fn media(self) -> &'static str {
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
}

//! Content negotiation: JSON (default), `image/svg+xml` and `text/csv` (issue 7).

use axum::body::Body;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::errors::ApiError;
use super::render;
use super::types::{CollineationPathResponse, FeatureTrajectoriesResponse};

/// The representation chosen for a response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    Json,
    Svg,
    Csv,
}

impl Representation {
    fn media(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Svg => "image/svg+xml",
            Self::Csv => "text/csv",
        }
    }
}

/// q-value of `media` under one Accept media range, if it matches.
fn q_for(range: &str, media: &str) -> Option<f32> {
    let mut parts = range.split(';');
    let pattern = parts.next()?.trim().to_ascii_lowercase();
    let q = parts
        .filter_map(|p| {
            p.trim()
                .strip_prefix("q=")
                .and_then(|v| v.trim().parse::<f32>().ok())
        })
        .next()
        .unwrap_or(1.0);
    let (kind, _) = media.split_once('/')?;
    let matches = pattern == media || pattern == "*/*" || pattern == format!("{kind}/*");
    // Exact ranges rank above wildcards at equal q.
    let specificity = if pattern == media {
        0.002
    } else if pattern == "*/*" {
        0.0
    } else {
        0.001
    };
    matches.then_some(q + specificity * (q > 0.0) as u8 as f32)
}

fn choose_from(
    headers: &HeaderMap,
    offered: &[Representation],
) -> Result<Representation, ApiError> {
    let accept: Vec<&str> = headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if accept.is_empty() {
        return Ok(offered[0]);
    }
    let mut best: Option<(f32, Representation)> = None;
    for &r in offered {
        let q = accept
            .iter()
            .filter_map(|range| q_for(range, r.media()))
            .fold(None, |a: Option<f32>, q| Some(a.map_or(q, |a| a.max(q))));
        if let Some(q) = q.filter(|q| *q > 0.0) {
            if best.is_none_or(|(b, _)| q > b) {
                best = Some((q, r));
            }
        }
    }
    let offered_list: Vec<&str> = offered.iter().map(|r| r.media()).collect();
    best.map(|(_, r)| r)
        .ok_or_else(|| ApiError::not_acceptable(&offered_list.join(", ")))
}

/// JSON, CSV, and SVG when `svg` is possible for this request.
pub fn choose(headers: &HeaderMap, svg: bool) -> Result<Representation, ApiError> {
    let offered: &[Representation] = if svg {
        &[
            Representation::Json,
            Representation::Svg,
            Representation::Csv,
        ]
    } else {
        &[Representation::Json, Representation::Csv]
    };
    choose_from(headers, offered).map_err(|mut e| {
        if !svg {
            e.detail.push_str(
                " (an SVG of /collineation-path needs `k`: it draws the camera path in F*)",
            );
        }
        e
    })
}

/// JSON only.
pub fn choose_json_only(headers: &HeaderMap) -> Result<(), ApiError> {
    choose_from(headers, &[Representation::Json]).map(|_| ())
}

fn with_type(body: Vec<u8>, media: &'static str) -> Response {
    let mut r = (StatusCode::OK, Body::from(body)).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    r
}

/// Serialize straight to bytes (no intermediate `serde_json::Value`).
pub fn json<T: Serialize>(body: &T) -> Response {
    json_sized(body, 1024)
}

/// [`json`] into a buffer of `capacity` bytes, so that a large response is not copied
/// as the buffer grows (a profile of /collineation-path showed 16 % of the time in
/// `memmove` without it).
pub fn json_sized<T: Serialize>(body: &T, capacity: usize) -> Response {
    let mut bytes = Vec::with_capacity(capacity);
    match serde_json::to_writer(&mut bytes, body) {
        Ok(()) => with_type(bytes, "application/json"),
        Err(e) => ApiError::field("body", format!("the response could not be serialized: {e}"))
            .into_response(),
    }
}

/// Expected JSON size of a path response: ~45 bytes a number.
pub fn path_capacity(body: &CollineationPathResponse) -> usize {
    2048 + body.samples.len() * (18 * 24 + 60)
        + body.camera.as_ref().map_or(0, |c| c.len() * (9 * 24 + 60))
}

/// Expected JSON size of a trajectories response.
pub fn features_capacity(body: &FeatureTrajectoriesResponse) -> usize {
    4096 + body.samples.points.len() * 4 * 21 + body.beta.len() * 60
}

pub fn render_path(
    repr: Representation,
    body: &CollineationPathResponse,
) -> Result<Response, ApiError> {
    Ok(match repr {
        Representation::Json => json(body),
        Representation::Csv => with_type(
            render::path_csv(body).into_bytes(),
            "text/csv; charset=utf-8",
        ),
        Representation::Svg => with_type(render::camera_svg(body).into_bytes(), "image/svg+xml"),
    })
}

pub fn render_features(
    repr: Representation,
    body: &FeatureTrajectoriesResponse,
    image_size: Option<[f64; 2]>,
) -> Result<Response, ApiError> {
    Ok(match repr {
        Representation::Json => json(body),
        Representation::Csv => with_type(
            render::features_csv(body).into_bytes(),
            "text/csv; charset=utf-8",
        ),
        Representation::Svg => with_type(
            render::trajectories_svg(body, image_size).into_bytes(),
            "image/svg+xml",
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(accept: &str) -> HeaderMap {
        let mut m = HeaderMap::new();
        m.insert(header::ACCEPT, HeaderValue::from_str(accept).unwrap());
        m
    }

    #[test]
    fn negotiation() {
        assert_eq!(
            choose(&HeaderMap::new(), true).unwrap(),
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
}

//! What a planning request's work holds in memory, estimated from what it asks before any
//! of it is done: the share of `--work-budget-bytes` it is admitted with
//! ([`Ticket::reserve`](super::admission::Ticket::reserve)). The figures are a little
//! over what was measured (peak RSS of one request, `tests/resources/main.rs`); CPU is
//! bounded by the deadline and the concurrency limit instead.

use super::negotiate::Representation;
use super::stream::PIECE;
use crate::geometry::features::request::FeatureRequest;
use crate::geometry::sensitivity::ValidateRequest;

/// Every request: its parsed body, its plan, the answer's head.
const BASE: usize = 64 << 10;
/// Per matched point: the plan's arrays (homogeneous points, β, residuals, inliers) and the
/// estimation's copies.
const PER_POINT: usize = 1024;
/// Per point-sample of an answer written whole (JSON, CBOR, CSV): the bytes, and the
/// samples computed for them.
const PER_POINT_SAMPLE_WHOLE: usize = 256;
/// Per sample of a /collineation-path answer written whole.
const PER_PATH_SAMPLE_WHOLE: usize = 1600;
/// Per point-sample of a picture: the samples, the SVG's node tree and its text.
const PER_POINT_SAMPLE_SVG: usize = 512;
/// Per point of `keep_in_view`: the QP's rows (the border functions near their bound at
/// each linearization time, a gradient row each, dense and sparse). 19 KB measured at
/// 2,000 points.
const PER_POINT_IN_VIEW: usize = 32 << 10;
/// Per point-sample of `uncertainty`: both sides of a difference and the covariances.
const PER_POINT_SAMPLE_UNCERTAINTY: usize = 64;
/// Per reference calibration of /validate, and per probe point.
const PER_REFERENCE: usize = 512;

/// An answer of `bytes` written whole holds them; a streamed one, a piece at a time.
fn answer(streamed: bool, bytes: usize) -> usize {
    if streamed {
        2 * PIECE
    } else {
        bytes
    }
}

/// /collineation-path, of `samples` samples.
pub fn path(samples: usize, repr: Representation, streamed: bool) -> usize {
    let held = match repr {
        Representation::Svg => samples.saturating_mul(3 * PER_POINT_SAMPLE_SVG),
        _ => answer(streamed, samples.saturating_mul(PER_PATH_SAMPLE_WHOLE)),
    };
    BASE.saturating_add(held)
}

/// /feature-trajectories, and the field that asks for most of it (what to ask less of).
pub fn features(
    req: &FeatureRequest,
    repr: Representation,
    streamed: bool,
) -> (usize, &'static str) {
    // A line is sampled as its two points, and a little more.
    let n = req
        .initial
        .len()
        .saturating_add(req.lines.len().saturating_mul(2));
    let point_samples = req.timing.count().saturating_mul(n);
    let held = match repr {
        Representation::Svg => point_samples.saturating_mul(PER_POINT_SAMPLE_SVG),
        _ => answer(
            streamed,
            point_samples.saturating_mul(PER_POINT_SAMPLE_WHOLE),
        ),
    };
    let in_view = if req.keep_in_view.is_some() {
        n.saturating_mul(PER_POINT_IN_VIEW)
    } else {
        0
    };
    let uncertainty = if req.uncertainty {
        point_samples.saturating_mul(PER_POINT_SAMPLE_UNCERTAINTY)
    } else {
        0
    };
    let field = if in_view > held.max(uncertainty) {
        "keep_in_view"
    } else if uncertainty > held {
        "uncertainty"
    } else {
        "samples"
    };
    let bytes = BASE
        .saturating_add(n.saturating_mul(PER_POINT))
        .saturating_add(held)
        .saturating_add(in_view)
        .saturating_add(uncertainty);
    (bytes, field)
}

/// /validate: two plans sampled together, one time at a time.
pub fn validate(req: &ValidateRequest) -> usize {
    let references = req.references.as_ref().map_or(4, Vec::len);
    let points = req.points.as_ref().map_or(25, |(initial, _)| initial.len());
    BASE.saturating_add(references.saturating_mul(PER_REFERENCE))
        .saturating_add(points.saturating_mul(2 * PER_POINT))
}

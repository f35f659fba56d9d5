//! The serving ceiling without its serialization (issue 6, "what dominates"): the stack
//! and the request parsing of `examples/ceiling.rs`, answering every request with a body
//! rendered once at startup, servopath's own answer to the load test's request
//! (`bench/requests/load_*.json`). `bench/load.sh` runs it beside the ceiling: what it
//! serves beyond the ceiling is what writing the JSON of each response costs.
//!
//!     cargo run --release --example prerendered -- 127.0.0.1:8091

mod support;

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::Response;
use axum::routing::post;
use axum::Router;
use servopath::api::errors::{ApiError, ApiJson, BodyLimit, DEFAULT_MAX_BODY_BYTES};
use servopath::api::handlers;
use servopath::api::negotiate::{features_capacity, json_sized, path_capacity};
use servopath::api::types::{CollineationPathRequest, FeatureTrajectoriesRequest};

/// The bodies served, one per route.
#[derive(Clone)]
struct Bodies {
    collineation: Bytes,
    features: Bytes,
}

impl BodyLimit for Bodies {
    fn max_body_bytes(&self) -> Result<usize, ApiError> {
        Ok(DEFAULT_MAX_BODY_BYTES)
    }

    fn body_budget(&self) -> Result<Option<servopath::server::Budget>, ApiError> {
        Ok(None)
    }
}

fn answer(body: &Bytes) -> Response {
    let mut r = Response::new(Body::from(body.clone()));
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    r
}

async fn collineation(
    State(bodies): State<Bodies>,
    ApiJson(_): ApiJson<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    Ok(answer(&bodies.collineation))
}

async fn features(
    State(bodies): State<Bodies>,
    ApiJson(_): ApiJson<FeatureTrajectoriesRequest>,
) -> Result<Response, ApiError> {
    Ok(answer(&bodies.features))
}

/// servopath's JSON for the load test's requests, as its handlers write it.
async fn render() -> Result<Bodies, Box<dyn std::error::Error>> {
    const LIMIT: usize = 1_000_000;
    let req: CollineationPathRequest =
        serde_json::from_str(include_str!("../bench/requests/load_collineation.json"))?;
    let path = handlers::collineation_path(&req, LIMIT).map_err(|e| e.detail)?;
    let collineation = json_sized(&path, path_capacity(&path)).into_body();
    let req: FeatureTrajectoriesRequest =
        serde_json::from_str(include_str!("../bench/requests/load_features.json"))?;
    let plan = handlers::feature_trajectories(&req, LIMIT, LIMIT).map_err(|e| e.detail)?;
    let features = json_sized(&plan, features_capacity(&plan)).into_body();
    Ok(Bodies {
        collineation: axum::body::to_bytes(collineation, usize::MAX).await?,
        features: axum::body::to_bytes(features, usize::MAX).await?,
    })
}

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8091".into());
    let bodies = render().await?;
    let app = Router::new()
        .route("/collineation-path", post(collineation))
        .route("/feature-trajectories", post(features))
        .with_state(bodies);
    support::serve("prerendered", &addr, app).await?;
    Ok(())
}

//! The serving ceiling of the load test: servopath's own stack (its accept loop, every
//! layer, admission and its work budget, the body extractor, the wire types, serde_json straight to bytes)
//! parsing every request and answering the very bytes servopath answers, without the
//! geometry. Each endpoint plans the first request it gets, once, and answers every
//! request after it with that answer, serialized anew: the same numbers cost the same to
//! print. `bench/load.sh` runs it beside servopath and prints the ratio.
//!
//!     cargo run --release --example ceiling -- 127.0.0.1:8090

use std::sync::{Arc, OnceLock};

use axum::extract::State;
use axum::response::Response;
use axum::routing::post;
use axum::Router;
use servopath::api::answer::answer_bytes;
use servopath::api::cost;
use servopath::api::encode::{write_json, Syntax};
use servopath::api::endpoints::collineation_path::{self, types::*};
use servopath::api::endpoints::feature_trajectories::{self, types::*};
use servopath::api::errors::ApiError;
use servopath::api::extract::{Admitted, ApiBody};
use servopath::api::negotiate::Representation;
use servopath::api::state::AppState;
use servopath::config::Config;
use servopath::geometry::features::request::FeatureRequest;
use servopath::geometry::path::request::PathRequest;
use servopath::geometry::Deadline;

/// A planned answer, and its size written.
type Planned<T> = Result<(T, usize), ApiError>;

static PATH: OnceLock<Planned<CollineationPathResponse>> = OnceLock::new();
static FEATURES: OnceLock<Planned<FeatureTrajectoriesResponse>> = OnceLock::new();

fn sized<T: serde::Serialize>(answer: T) -> (T, usize) {
    let mut bytes = Vec::new();
    write_json(&mut bytes, &answer);
    (answer, bytes.len())
}

/// The answer written again, into a buffer of its size, as servopath writes its own.
fn written<T: serde::Serialize>(planned: &Planned<T>) -> Result<Response, ApiError> {
    let (answer, size) = planned.as_ref().map_err(Clone::clone)?;
    let mut bytes = Vec::with_capacity(*size);
    write_json(&mut bytes, answer);
    Ok(answer_bytes(Syntax::Json, bytes))
}

async fn collineation(
    State(state): State<Arc<AppState>>,
    Admitted(mut ticket): Admitted,
    ApiBody(req): ApiBody<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    let req = PathRequest::from(req);
    let samples = req.timing.count();
    ticket.reserve(cost::path(samples, Representation::Json, false), "samples")?;
    written(PATH.get_or_init(|| {
        let bounds = state.limits.bounds();
        Ok(sized(
            collineation_path::answer(req, &bounds, Deadline::NONE)?.response()?,
        ))
    }))
}

async fn features(
    State(state): State<Arc<AppState>>,
    Admitted(mut ticket): Admitted,
    ApiBody(req): ApiBody<FeatureTrajectoriesRequest>,
) -> Result<Response, ApiError> {
    let req = FeatureRequest::from(req);
    let (bytes, field) = cost::features(&req, Representation::Json, false);
    ticket.reserve(bytes, field)?;
    written(FEATURES.get_or_init(|| {
        let bounds = state.limits.bounds();
        Ok(sized(
            feature_trajectories::answer(req, &bounds, Deadline::NONE)?.response()?,
        ))
    }))
}

#[tokio::main]
async fn main() -> std::io::Result<()> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8090".into());
    let config = Config::default();
    let state = AppState::new(config.limits(), None);
    let routes = Router::new()
        .route("/collineation-path", post(collineation))
        .route("/feature-trajectories", post(features))
        .with_state(state.clone());
    let app = servopath::server::with_layers(routes, &state, &config);
    let listener = tokio::net::TcpListener::bind(&addr).await?;
    println!("ceiling listening on http://{}", listener.local_addr()?);
    servopath::server::serve_app(listener, &config, app, state, std::future::pending()).await
}

//! The serving ceiling of the load test: servopath's own stack (its accept loop, every
//! layer, admission, the JSON extractor, the wire types, serde_json straight to bytes)
//! parsing the same requests and answering JSON of the same shape and size, without
//! computing any geometry. `bench/load.sh` runs it beside servopath and prints the ratio.
//!
//!     cargo run --release --example ceiling -- 127.0.0.1:8090

use std::sync::Arc;

use axum::extract::State;
use axum::response::Response;
use axum::routing::post;
use axum::Router;
use servopath::api::errors::ApiError;
use servopath::api::extract::ApiBody;
use servopath::api::negotiate::json;
use servopath::api::state::AppState;
use servopath::api::types::*;
use servopath::config::Config;

/// Scales a short decimal to a number with all 17 digits, as a computed one has.
const DIGITS: f64 = 1.000_000_000_123_456_7;

/// A filler number with as many digits as a computed one.
fn filler(seed: f64, i: usize) -> f64 {
    (seed + i as f64 * 0.123_456_789_012_345_6) * DIGITS
}

fn filler_matrix(seed: f64) -> Matrix3 {
    let f = |i| filler(seed, i);
    Matrix3([[f(0), f(1), f(2)], [f(3), f(4), f(5)], [f(6), f(7), f(8)]])
}

fn filler_vector(seed: f64) -> Vector3 {
    Vector3([filler(seed, 0), filler(seed, 1), filler(seed, 2)])
}

/// `v` with full digits, scaled by `w`: a vector of the size and magnitude of a pose.
fn scaled(v: [f64; 3], w: f64) -> Vector3 {
    Vector3(v.map(|x| x * DIGITS * w))
}

/// G0 blended into the identity by `q`, and its rate: numbers of the magnitudes a real
/// path has (pixel-sized third column, 1e-4 bottom row), so that the response has the
/// size and the formatting cost of a computed one. No geometry: one multiply-add each.
fn blend(g0: &Matrix3, q: f64, rate: f64) -> (Matrix3, Matrix3) {
    let mut g = [[0.0; 3]; 3];
    let mut g_dot = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let id = if i == j { 1.0 } else { 0.0 };
            let a = g0.0[i][j] * DIGITS;
            g[i][j] = a * (1.0 - q) + id * q;
            g_dot[i][j] = (id - a) * rate;
        }
    }
    (Matrix3(g), Matrix3(g_dot))
}

fn sample_count(samples: Option<u64>, times: &Option<Vec<f64>>) -> usize {
    times
        .as_ref()
        .map_or(samples.unwrap_or(11) as usize, Vec::len)
}

const ROTATION: [f64; 3] = [0.15, -0.35, 0.4];
const TRANSLATION: [f64; 3] = [0.1, 0.2, 0.3];
const NORMAL: [f64; 3] = [0.1, -0.15, 0.98];
const CENTRE: [f64; 3] = [-0.27, -0.16, -0.21];

fn decomposition() -> DecompositionWire {
    let c = |w| CandidateWire {
        rotation: scaled(ROTATION, w),
        translation: scaled(TRANSLATION, w),
        normal: scaled(NORMAL, w),
    };
    DecompositionWire {
        rotation: scaled(ROTATION, 1.0),
        translation: scaled(TRANSLATION, 1.0),
        normal: scaled(NORMAL, 1.0),
        ambiguous: false,
        selected: 0,
        reason: DecompositionReason::NormalHint,
        candidates: vec![c(1.0), c(-0.47)],
    }
}

async fn collineation(
    State(_): State<Arc<AppState>>,
    ApiBody(req): ApiBody<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    let n = sample_count(req.samples, &req.times);
    let step = |k: usize| k as f64 / (n.max(2) - 1) as f64;
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let samples = (0..n)
        .map(|k| {
            let t = step(k);
            let (g, g_dot) = blend(&req.g0, smooth(t), 6.0 * t * (1.0 - t));
            PathSampleWire {
                t,
                time_s: None,
                q: smooth(t),
                g,
                g_dot,
            }
        })
        .collect();
    let camera = req.k.map(|_| {
        (0..n)
            .map(|k| {
                let t = step(k);
                let w = 1.0 - smooth(t);
                CameraWire {
                    t,
                    time_s: None,
                    rotation: scaled(ROTATION, w),
                    translation: scaled(TRANSLATION, w),
                    centre: scaled(CENTRE, w),
                }
            })
            .collect()
    });
    let seed = req.g0.0[0][0];
    let body = CollineationPathResponse {
        motion: Motion::General,
        scale: filler(seed, 1),
        rotation_angle: filler(seed, 2),
        fit_residual: filler(seed, 3) * 1e-15,
        decomposition: Some(decomposition()),
        samples,
        camera,
        warnings: Vec::new(),
    };
    Ok(json(&body))
}

async fn features(
    State(_): State<Arc<AppState>>,
    ApiBody(req): ApiBody<FeatureTrajectoriesRequest>,
) -> Result<Response, ApiError> {
    let n = sample_count(req.samples, &req.times);
    let m = req.points.len();
    let times: Vec<f64> = (0..n).map(|k| k as f64 / (n.max(2) - 1) as f64).collect();
    let mut points = Vec::with_capacity(n * m);
    let mut velocities = Vec::with_capacity(n * m);
    for t in &times {
        for p in &req.points {
            points.push([filler(p.desired.0[0], 1) + t, filler(p.desired.0[1], 2) + t]);
            velocities.push([filler(p.initial.0[0], 3) - t, filler(p.initial.0[1], 4) - t]);
        }
    }
    let body = FeatureTrajectoriesResponse {
        motion: Motion::General,
        g0: filler_matrix(1.0),
        g0_source: G0Source::Estimated,
        plane: PlaneKind::Coplanar,
        plane_points: None,
        scale: filler(1.0, 5),
        epipole: Some(filler_vector(3.0)),
        epipole_source: Some(EpipoleSource::Decomposition),
        beta: vec![0.0; m],
        residual_px: (0..m).map(|i| filler(1e-7, i)).collect(),
        inliers: vec![true; m],
        samples: FeatureSamples {
            times,
            duration_s: None,
            point_count: m,
            points,
            velocities,
        },
        visibility: None,
        decomposition: Some(decomposition()),
        warnings: Vec::new(),
    };
    Ok(json(&body))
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
        .route_layer(servopath::server::admission(&config))
        .with_state(state.clone());
    let app = servopath::server::with_layers(routes, &state, &config);
    let listener = tokio::net::TcpListener::bind(&addr).await?;
    println!("ceiling listening on http://{}", listener.local_addr()?);
    servopath::server::serve_app(listener, &config, app, state, std::future::pending()).await
}

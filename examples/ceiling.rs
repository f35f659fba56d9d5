//! The serving ceiling for the load test (issue 6): the same stack (tokio, axum, the
//! service's own JSON extractor and wire types, serde_json straight to bytes) parsing the
//! same requests and answering responses of the same shape and size, without computing
//! any geometry. `bench/load.sh` runs it beside servopath and reports the ratio.
//!
//!     cargo run --release --example ceiling -- 127.0.0.1:8090

use axum::extract::State;
use axum::response::Response;
use axum::routing::post;
use axum::Router;
use servopath::api::errors::{ApiError, ApiJson};
use servopath::api::negotiate::{features_capacity, json_sized, path_capacity};
use servopath::api::types::*;

/// A filler number with as many digits as a computed one.
fn filler(seed: f64, i: usize) -> f64 {
    (seed + i as f64 * 0.123_456_789_012_345_6) * 1.000_000_000_123
}

fn filler_matrix(seed: f64) -> Matrix3 {
    let f = |i| filler(seed, i);
    Matrix3([[f(0), f(1), f(2)], [f(3), f(4), f(5)], [f(6), f(7), f(8)]])
}

fn filler_vector(seed: f64) -> Vector3 {
    Vector3([filler(seed, 0), filler(seed, 1), filler(seed, 2)])
}

fn sample_count(samples: Option<u64>, times: &Option<Vec<f64>>) -> usize {
    times
        .as_ref()
        .map_or(samples.unwrap_or(11) as usize, Vec::len)
}

fn decomposition(seed: f64) -> DecompositionWire {
    let c = || CandidateWire {
        rotation: filler_vector(seed),
        translation: filler_vector(seed + 1.0),
        normal: filler_vector(seed + 2.0),
    };
    DecompositionWire {
        rotation: filler_vector(seed),
        translation: filler_vector(seed + 1.0),
        normal: filler_vector(seed + 2.0),
        ambiguous: false,
        selected: 0,
        reason: "normal_hint".into(),
        candidates: vec![c(), c()],
    }
}

async fn collineation(
    State(()): State<()>,
    ApiJson(req): ApiJson<CollineationPathRequest>,
) -> Result<Response, ApiError> {
    let n = sample_count(req.samples, &req.times);
    let seed = req.g0.0[0][0];
    let samples = (0..n)
        .map(|k| {
            let t = k as f64 / (n.max(2) - 1) as f64;
            PathSampleWire {
                t,
                time_s: None,
                q: t * t * (3.0 - 2.0 * t),
                g: filler_matrix(seed + t),
                g_dot: filler_matrix(seed - t),
            }
        })
        .collect();
    let camera = req.k.map(|_| {
        (0..n)
            .map(|k| {
                let t = k as f64 / (n.max(2) - 1) as f64;
                CameraWire {
                    t,
                    time_s: None,
                    rotation: filler_vector(t),
                    translation: filler_vector(t + 1.0),
                    centre: filler_vector(t + 2.0),
                }
            })
            .collect()
    });
    let body = CollineationPathResponse {
        motion: Motion::General,
        scale: filler(seed, 1),
        rotation_angle: filler(seed, 2),
        fit_residual: filler(seed, 3) * 1e-16,
        decomposition: Some(decomposition(seed)),
        samples,
        camera,
        warnings: Vec::new(),
    };
    Ok(json_sized(&body, path_capacity(&body)))
}

async fn features(
    State(()): State<()>,
    ApiJson(req): ApiJson<FeatureTrajectoriesRequest>,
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
        g0_source: "estimated".into(),
        plane: "coplanar".into(),
        plane_points: None,
        scale: filler(1.0, 5),
        epipole: Some(filler_vector(3.0)),
        epipole_source: Some("decomposition".into()),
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
        decomposition: Some(decomposition(2.0)),
        warnings: Vec::new(),
    };
    Ok(json_sized(&body, features_capacity(&body)))
}

#[tokio::main]
async fn main() -> std::io::Result<()> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8090".into());
    let app = Router::new()
        .route("/collineation-path", post(collineation))
        .route("/feature-trajectories", post(features))
        .with_state(());
    let listener = tokio::net::TcpListener::bind(&addr).await?;
    println!("ceiling listening on http://{}", listener.local_addr()?);
    axum::serve(listener, app).await
}

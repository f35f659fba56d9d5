//! Large answers are written piece by piece (`src/api/stream.rs`); they must be, byte for
//! byte, the JSON or CBOR serde writes for the whole answer, and arrive in pieces.

use crate::support::http::{json_post, oneshot};
use crate::support::json::{mat_json, points_json};
use crate::support::scene::{Class, Rng, Scene};
use axum::body::Body;
use http_body_util::BodyExt;
use serde_json::{json, Value};
use servopath::api::answer::{whole, Answer};
use servopath::api::encode::Syntax;
use servopath::api::endpoints::collineation_path::{self, types::CollineationPathRequest};
use servopath::api::endpoints::feature_trajectories::{self, types::FeatureTrajectoriesRequest};
use servopath::config::Config;
use servopath::geometry::Deadline;

/// The frames of a body, in order.
async fn frames(body: Body) -> Vec<bytes::Bytes> {
    let mut body = body;
    let mut out = Vec::new();
    while let Some(frame) = body.frame().await {
        if let Ok(data) = frame.unwrap().into_data() {
            out.push(data);
        }
    }
    out
}

/// Requests of every motion class, with and without K, duration and image size.
fn requests(rng: &mut Rng) -> (Vec<Value>, Vec<Value>) {
    let (mut paths, mut features) = (Vec::new(), Vec::new());
    for class in [Class::Rotation, Class::Translation, Class::General] {
        for with_k in [false, true] {
            let scene = Scene::visible(rng, class);
            let mut path =
                json!({"g0": mat_json(&(scene.collineation_at(0.0) * 3.0)), "samples": 3000});
            let xs = scene.points(rng, 12, 0);
            let mut feature = json!({"points": points_json(&scene, &xs), "samples": 700});
            if with_k {
                for body in [&mut path, &mut feature] {
                    body["k"] = mat_json(&scene.k);
                    body["duration_s"] = json!(2.5);
                }
                feature["image_size"] = json!([640, 480]);
            }
            if class == Class::General && !with_k {
                continue; // a general motion needs K
            }
            paths.push(path);
            features.push(feature);
        }
    }
    (paths, features)
}

#[tokio::test]
async fn streamed_answers_are_the_bytes_of_the_whole_answer() {
    let bounds = Config::default().limits().bounds();
    let mut rng = Rng::new(2024);
    let (paths, features) = requests(&mut rng);
    for syntax in [Syntax::Json, Syntax::Cbor] {
        for body in &paths {
            let req: CollineationPathRequest = serde_json::from_value(body.clone()).unwrap();
            let plan =
                || collineation_path::answer(req.clone().into(), &bounds, Deadline::NONE).unwrap();
            let whole = whole(syntax, &plan().response().unwrap(), "g0").unwrap();
            let streamed = plan().data(syntax, true).unwrap();
            let one = plan().data(syntax, false).unwrap();
            assert_same_bytes(whole, streamed, one, &format!("{syntax:?} {body}")).await;
        }
        for body in &features {
            let req: FeatureTrajectoriesRequest = serde_json::from_value(body.clone()).unwrap();
            let plan = || {
                feature_trajectories::answer(req.clone().into(), &bounds, Deadline::NONE).unwrap()
            };
            let whole = whole(syntax, &plan().response().unwrap(), "points").unwrap();
            let streamed = plan().data(syntax, true).unwrap();
            let one = plan().data(syntax, false).unwrap();
            assert_same_bytes(whole, streamed, one, &format!("{syntax:?} {body}")).await;
        }
    }
}

/// The answer written piece by piece, and written in one buffer, are the bytes of the
/// whole answer serialized at once; the first comes in more than two pieces.
async fn assert_same_bytes(
    whole: axum::response::Response,
    streamed: axum::response::Response,
    one: axum::response::Response,
    label: &str,
) {
    let whole = frames(whole.into_body()).await.concat();
    let pieces = frames(streamed.into_body()).await;
    assert!(pieces.len() > 2, "{} pieces: {label}", pieces.len());
    assert_eq!(pieces.concat(), whole, "{label}");
    assert_eq!(frames(one.into_body()).await.concat(), whole, "{label}");
}

#[tokio::test]
async fn large_answers_are_streamed_and_small_ones_are_not() {
    let config = Config::default();
    let mut rng = Rng::new(7);
    let scene = Scene::visible(&mut rng, Class::General);
    let g0 = mat_json(&scene.collineation_at(0.0));
    let k = mat_json(&scene.k);
    for (samples, streamed) in [(11, false), (10_000, true)] {
        let body = json!({"g0": g0, "k": k, "samples": samples}).to_string();
        let r = oneshot(&config, json_post("/collineation-path", &body)).await;
        assert_eq!(r.status, 200);
        assert_eq!(
            r.headers.get("content-length").is_none(),
            streamed,
            "{samples}"
        );
        assert_eq!(r.json()["samples"].as_array().unwrap().len(), samples);
    }
}

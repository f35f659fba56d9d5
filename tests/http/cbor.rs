//! CBOR (RFC 8949) answers and bodies: the JSON contract, field for field and number for
//! number, and the same errors for the same faults.

use crate::support::http::{json_post, oneshot, Answer};
use crate::support::json::{lines_json, mat_json, points_json};
use crate::support::scene::{Class, Rng, Scene};
use axum::body::Body;
use axum::http::Request;
use serde_json::{json, Value};
use servopath::config::Config;

fn cbor_of(value: &Value) -> Vec<u8> {
    minicbor_serde::to_vec(value).unwrap()
}

fn value_of_cbor(bytes: &[u8]) -> Value {
    minicbor_serde::from_slice(bytes).expect("a CBOR item")
}

/// A POST of `body` as `content_type`, asking for `accept`.
fn request(path: &str, content_type: &str, accept: &str, body: Vec<u8>) -> Request<Body> {
    Request::post(path)
        .header("content-type", content_type)
        .header("accept", accept)
        .body(Body::from(body))
        .unwrap()
}

async fn ask(path: &str, content_type: &str, accept: &str, body: Vec<u8>) -> Answer {
    oneshot(
        &Config::default(),
        request(path, content_type, accept, body),
    )
    .await
}

/// The same structure, keys and values, every number the same double to the bit
/// (integers the same integers).
fn assert_same(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys = |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<Vec<_>>();
            assert_eq!(keys(x), keys(y), "keys at {at}");
            for (k, v) in x {
                assert_same(v, &y[k], &format!("{at}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "length at {at}");
            for (i, (v, w)) in x.iter().zip(y).enumerate() {
                assert_same(v, w, &format!("{at}[{i}]"));
            }
        }
        (Value::Number(x), Value::Number(y)) => match (x.as_u64(), y.as_u64()) {
            (Some(i), Some(j)) => assert_eq!(i, j, "at {at}"),
            _ => assert_eq!(
                x.as_f64().unwrap().to_bits(),
                y.as_f64().unwrap().to_bits(),
                "at {at}: {x} against {y}"
            ),
        },
        _ => assert_eq!(a, b, "at {at}"),
    }
}

/// Requests of every endpoint on ground-truth scenes, small and large (streamed).
fn requests() -> Vec<(&'static str, Value)> {
    let mut rng = Rng::new(88);
    let mut out = Vec::new();
    for class in [Class::Rotation, Class::Translation, Class::General] {
        let scene = Scene::visible(&mut rng, class);
        let g0 = mat_json(&(scene.collineation_at(0.0) * -2.5));
        let k = mat_json(&scene.k);
        let normal = json!([scene.normal.x, scene.normal.y, scene.normal.z]);
        let xs = scene.points(&mut rng, 8, if class == Class::General { 4 } else { 0 });
        let points = points_json(&scene, &xs);
        out.push((
            "/collineation-path",
            json!({"g0": g0, "k": k, "normal_hint": normal, "duration_s": 3.0}),
        ));
        out.push((
            "/collineation-path",
            json!({"g0": g0, "k": k, "normal_hint": normal, "samples": 2000}),
        ));
        out.push((
            "/feature-trajectories",
            json!({"points": points, "k": k, "image_size": [scene.width, scene.height]}),
        ));
        out.push((
            "/feature-trajectories",
            json!({"points": points, "k": k, "samples": 1000, "duration_s": 2.0}),
        ));
        out.push((
            "/validate",
            json!({"g0": g0, "k_hat": k, "normal_hint": normal}),
        ));
        out.push(("/validate", json!({"points": points, "k_hat": k})));
        if class == Class::General {
            // Lines, small and streamed.
            let ends = scene.points(&mut rng, 0, 4);
            let lines = lines_json(&scene, &[(ends[0], ends[1]), (ends[2], ends[3])]);
            for samples in [11, 1000] {
                out.push((
                    "/feature-trajectories",
                    json!({"points": points, "lines": lines, "k": k, "samples": samples}),
                ));
            }
        }
    }
    out
}

#[tokio::test]
async fn cbor_answers_are_the_json_answers_number_for_number() {
    for (path, body) in requests() {
        let json_answer = ask(
            path,
            "application/json",
            "application/json",
            body.to_string().into_bytes(),
        )
        .await;
        assert_eq!(json_answer.status, 200, "{path} {body}");
        let cbor_answer = ask(
            path,
            "application/json",
            "application/cbor",
            body.to_string().into_bytes(),
        )
        .await;
        assert_eq!(cbor_answer.status, 200, "{path}");
        assert_eq!(cbor_answer.headers["content-type"], "application/cbor");
        let from_json: Value = serde_json::from_slice(&json_answer.body).unwrap();
        assert_same(&from_json, &value_of_cbor(&cbor_answer.body), path);
        // A double is nine bytes, never shortened: a 0.5 or a 1.0 too.
        let mut floats = 0;
        for token in minicbor::Decoder::new(&cbor_answer.body).tokens() {
            match token.unwrap() {
                minicbor::data::Token::F64(_) => floats += 1,
                minicbor::data::Token::F32(_) | minicbor::data::Token::F16(_) => {
                    panic!("a shortened float in {path}")
                }
                _ => {}
            }
        }
        assert!(floats > 10, "{floats} floats");
    }
}

#[tokio::test]
async fn cbor_requests_are_answered_as_their_json_twins() {
    for (path, body) in requests() {
        let from_json = ask(
            path,
            "application/json",
            "application/json",
            body.to_string().into_bytes(),
        )
        .await;
        let from_cbor = ask(path, "application/cbor", "application/json", cbor_of(&body)).await;
        assert_eq!(
            from_cbor.status,
            200,
            "{path}: {}",
            String::from_utf8_lossy(&from_cbor.body)
        );
        assert_eq!(from_cbor.body, from_json.body, "{path}");
    }
}

/// Python's cbor2 and most encoders write `1` as an integer: numbers are numbers.
#[tokio::test]
async fn integers_where_numbers_are_expected() {
    let body = json!({"g0": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "samples": 3, "duration_s": 2});
    let a = ask(
        "/collineation-path",
        "application/cbor",
        "application/cbor",
        cbor_of(&body),
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    assert_eq!(value_of_cbor(&a.body)["motion"], "none");
}

#[tokio::test]
async fn the_same_faults_get_the_same_problems() {
    let g0 = json!([[0.9, -0.43589, 0], [0.43589, 0.9, 0], [0, 0, 1]]);
    let path = "/collineation-path";
    let cases: Vec<(Value, u16, &str)> = vec![
        (json!({"g0": "identity"}), 422, "g0"),
        (json!({"g0": [[1, 0], [0, 1]]}), 422, "g0[0]"),
        (json!({"g0": g0, "sampels": 5}), 422, "sampels"),
        (json!({"samples": 5}), 422, "g0"),
        (json!({"g0": g0, "motion": "sideways"}), 422, "motion"),
        (json!({"g0": g0, "samples": 1}), 422, "samples"),
    ];
    for (body, status, field) in cases {
        for (content_type, bytes) in [
            ("application/json", body.to_string().into_bytes()),
            ("application/cbor", cbor_of(&body)),
        ] {
            let a = ask(path, content_type, "application/json", bytes).await;
            assert_eq!(a.status, status, "{content_type} {body}");
            let v = a.problem();
            assert_eq!(v["errors"][0]["field"], field, "{content_type} {body}: {v}");
        }
    }
    // Not CBOR at all, cut short, or with bytes after its item: 400.
    let whole = cbor_of(&json!({"g0": g0}));
    for bad in [
        vec![0xff, 0x00, 0x13],
        whole[..whole.len() - 3].to_vec(),
        [whole.clone(), vec![0x01]].concat(),
    ] {
        let a = ask(path, "application/cbor", "application/json", bad.clone()).await;
        assert_eq!(
            a.status,
            400,
            "{bad:02x?}: {}",
            String::from_utf8_lossy(&a.body)
        );
        assert_eq!(a.problem()["type"], "urn:servopath:problem:malformed-cbor");
    }
    // Over the body limit: 413, as for JSON.
    let config = Config {
        max_body_bytes: 1000,
        ..Config::default()
    };
    let big = cbor_of(&json!({"g0": g0, "times": vec![0.5; 200]}));
    assert!(big.len() > 1000);
    let a = oneshot(
        &config,
        request(path, "application/cbor", "application/json", big),
    )
    .await;
    assert_eq!(a.status, 413);
    // Numbers CBOR can carry and JSON cannot: NaN and infinity are refused, naming the
    // field. (serde_json has no NaN: these bodies are written from typed values.)
    let rotation = [[0.9, -0.43589, 0.0], [0.43589, 0.9, 0.0], [0.0, 0.0, 1.0]];
    let mut nan_g0 = rotation;
    nan_g0[0][0] = f64::NAN;
    let bodies = [
        (
            "g0",
            minicbor_serde::to_vec(&Typed {
                g0: nan_g0,
                duration_s: None,
                times: None,
            }),
        ),
        (
            "duration_s",
            minicbor_serde::to_vec(&Typed {
                g0: rotation,
                duration_s: Some(f64::INFINITY),
                times: None,
            }),
        ),
        (
            "times[0]",
            minicbor_serde::to_vec(&Typed {
                g0: rotation,
                duration_s: None,
                times: Some(vec![f64::NAN]),
            }),
        ),
    ];
    for (field, bytes) in bodies {
        let a = ask(path, "application/cbor", "application/json", bytes.unwrap()).await;
        assert_eq!(a.status, 422, "{field}");
        assert_eq!(a.problem()["errors"][0]["field"], field);
    }
    let a = oneshot(
        &Config::default(),
        json_post(path, &json!({"g0": g0}).to_string()),
    )
    .await;
    assert_eq!(a.status, 200);
}

/// A request with the numbers JSON cannot write.
#[derive(serde::Serialize)]
struct Typed {
    g0: [[f64; 3]; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    duration_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    times: Option<Vec<f64>>,
}

/// A body that begins with the self-described CBOR tag (55799, which cbor2 and many
/// encoders write first) is the body without it.
#[tokio::test]
async fn the_self_described_cbor_tag_is_taken_off() {
    let body = json!({"g0": [[1.0, 0.0, 5.0], [0.0, 1.0, -3.0], [0.0, 0.0, 1.0]], "samples": 3});
    let plain = ask(
        "/collineation-path",
        "application/cbor",
        "application/json",
        cbor_of(&body),
    )
    .await;
    assert_eq!(plain.status, 200);
    let mut tagged = vec![0xd9, 0xd9, 0xf7];
    tagged.extend(cbor_of(&body));
    let a = ask(
        "/collineation-path",
        "application/cbor",
        "application/json",
        tagged,
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    assert_eq!(a.body, plain.body);
    // Only as the first item's tag: twice is one tag on a tagged item, a schema mismatch.
    let mut twice = vec![0xd9, 0xd9, 0xf7, 0xd9, 0xd9, 0xf7];
    twice.extend(cbor_of(&body));
    let a = ask(
        "/collineation-path",
        "application/cbor",
        "application/json",
        twice,
    )
    .await;
    assert_eq!(a.status, 422);
}

//! "No request may panic the server, hang it, or put NaN or infinity in a response"
//! (API.md), over loopback: valid requests of ground-truth scenes, mutated at random
//! (extreme and degenerate numbers, arrays cut short or grown, values of the wrong type,
//! optional fields added), must each be answered 200 or 422 (the body is always valid
//! JSON: 400 is for a body that is not), as JSON whose every number is finite, and every
//! refusal must name the field to fix.

use crate::support::json::{mat_json, points_json};
use crate::support::scene::{Class, Rng, Scene};
use crate::support::server::spawn_default;
use serde_json::{json, Value};

/// Requests per endpoint.
const CASES: usize = 150;

/// Numbers that have broken numerical code before: zeros of both signs, the ends of
/// the range of a double, subnormals, and values near the defaults.
const EXTREMES: [f64; 16] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    1e-300,
    -1e-300,
    5e-324,
    1e300,
    -1e300,
    1e-12,
    1e12,
    0.5,
    2.0,
    640.0,
    1.000_000_000_1,
    1e-7,
];

/// Values of the wrong type for any field.
fn junk(rng: &mut Rng) -> Value {
    match rng.next_u64() % 8 {
        0 => Value::Null,
        1 => json!("x"),
        2 => json!(true),
        3 => json!({}),
        4 => json!([]),
        5 => json!([[]]),
        6 => json!(-1),
        _ => json!([1, 2]),
    }
}

fn pick<T: Clone>(rng: &mut Rng, xs: &[T]) -> T {
    xs[rng.next_u64() as usize % xs.len()].clone()
}

/// `v` with each leaf changed with probability `p`.
fn mutate(rng: &mut Rng, v: &Value, p: f64) -> Value {
    match v {
        Value::Number(n) if rng.unit() < p => {
            let x = n.as_f64().unwrap_or(0.0);
            match rng.next_u64() % 4 {
                0 => json!(pick(rng, &EXTREMES)),
                1 => json!(x * (1.0 + 1e-6 * rng.gauss())),
                2 => json!(-x),
                _ => junk(rng),
            }
        }
        Value::Array(items) => {
            let mut out: Vec<Value> = items.iter().map(|x| mutate(rng, x, p)).collect();
            if !out.is_empty() && rng.unit() < p {
                match rng.next_u64() % 3 {
                    0 => {
                        let keep = rng.next_u64() as usize % out.len();
                        out.truncate(keep);
                    }
                    1 => out.push(out[0].clone()),
                    _ => {
                        let first = out[0].clone();
                        out.iter_mut().for_each(|x| *x = first.clone());
                    }
                }
            }
            Value::Array(out)
        }
        Value::Object(fields) => Value::Object(
            fields
                .iter()
                .map(|(k, x)| (k.clone(), mutate(rng, x, p)))
                .collect(),
        ),
        other => other.clone(),
    }
}

/// Optional fields an endpoint takes, with values to try.
fn optional_fields(path: &str) -> Vec<(&'static str, Vec<Value>)> {
    let timing = vec![
        ("samples", vec![json!(2), json!(3), json!(1), json!(0)]),
        (
            "times",
            vec![json!([0.5]), json!([1, 0, 0.5]), json!([]), json!([0, 0])],
        ),
        (
            "motion",
            vec![
                json!("auto"),
                json!("rotation"),
                json!("translation"),
                json!("general"),
            ],
        ),
    ];
    let mut fields = timing;
    if path != "/validate" {
        fields.push(("duration_s", vec![json!(1e-300), json!(1e300), json!(0.5)]));
        fields.push(("tolerance", vec![json!(1e-300), json!(0.9), json!(1e-6)]));
        fields.push((
            "normal_hint",
            vec![json!([0, 0, 0]), json!([0, 0, -1]), json!([1e300, 0, 0])],
        ));
    }
    if path == "/feature-trajectories" {
        fields.push((
            "epipole",
            vec![
                json!([0, 0, 1e-300]),
                json!([1, 2, 0]),
                json!([320, 240, 1]),
            ],
        ));
        fields.push((
            "image_size",
            vec![json!([640, 480]), json!([1, 1]), json!([1e300, 1e300])],
        ));
        fields.push(("plane_points", vec![json!([0, 1, 2]), json!([0, 1, 99])]));
        fields.push((
            "robust",
            vec![json!({"threshold_px": 2.0}), json!({"threshold_px": 1e300})],
        ));
    }
    fields
}

/// Every number in `v` is finite (serde_json cannot even hold NaN or infinity; this
/// also catches a finite number printed as something else).
fn all_finite(v: &Value) -> bool {
    match v {
        Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        Value::Array(xs) => xs.iter().all(all_finite),
        Value::Object(m) => m.values().all(all_finite),
        _ => true,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutated_requests_are_answered_clearly_and_finitely() {
    let server = spawn_default().await;
    let client = reqwest::Client::builder()
        .timeout(std::time::Duration::from_secs(30))
        .build()
        .unwrap();
    let mut rng = Rng::new(61);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 8, 4);
    let g0 = mat_json(&scene.collineation_at(0.0));
    let k = mat_json(&scene.k);
    let bases = [
        (
            "/collineation-path",
            json!({"g0": g0, "k": k, "motion": "general", "normal_hint": [0, 0, 1], "samples": 5}),
        ),
        (
            "/feature-trajectories",
            json!({"points": points_json(&scene, &xs), "k": k, "samples": 5}),
        ),
        ("/validate", json!({"g0": g0, "k_hat": k, "samples": 5})),
    ];
    let mut answered = std::collections::BTreeMap::new();
    for (path, base) in &bases {
        for case in 0..CASES {
            let p = [0.02, 0.1, 0.3][case % 3];
            let mut body = mutate(&mut rng, base, p);
            for (name, values) in optional_fields(path) {
                if rng.unit() < 0.1 {
                    body[name] = pick(&mut rng, &values);
                }
            }
            let r = client
                .post(server.url(path))
                .json(&body)
                .send()
                .await
                .unwrap_or_else(|e| panic!("{path} {body}: no answer: {e}"));
            let status = r.status().as_u16();
            let v: Value = r
                .json()
                .await
                .unwrap_or_else(|e| panic!("{path} {body}: not JSON: {e}"));
            assert!(matches!(status, 200 | 422), "{path} {body}: {status} {v}");
            assert!(all_finite(&v), "{path} {body}: a non-finite number in {v}");
            if status == 422 {
                let detail = v["detail"].as_str().unwrap_or("");
                assert!(!detail.is_empty(), "{path} {body}: no detail in {v}");
                let field = v["errors"][0]["field"].as_str().unwrap_or("");
                assert!(!field.is_empty(), "{path} {body}: no field in {v}");
            }
            *answered.entry((*path, status)).or_insert(0) += 1;
        }
    }
    // The mutations reach both sides: plans and refusals, on every endpoint.
    for (path, _) in &bases {
        for status in [200, 422] {
            assert!(
                answered.get(&(*path, status)).copied().unwrap_or(0) > 5,
                "{path}: too few {status} answers ({answered:?}): the mutations miss"
            );
        }
    }
    // Still alive and ready.
    let r = client.get(server.url("/readyz")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}

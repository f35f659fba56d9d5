//! The contract's corners, as a fuzzer and a careful reader found them: content
//! negotiation by specificity, integers written as floats, the field named at fault,
//! details that quote little of the caller's input, and the fields each endpoint takes.
//! In process (`tower::oneshot`) unless a socket is the point.

use crate::support::http::{json_post, oneshot, post, raw_exchange, Via, JSON};
use crate::support::json::{mat_json, points_json};
use crate::support::scene::{Class, Rng, Scene};
use crate::support::server::spawn_default;
use axum::body::Body;
use axum::http::Request;
use serde_json::{json, Value};
use servopath::config::Config;

const ROTATION: &str = "[[0.9,-0.43589,0],[0.43589,0.9,0],[0,0,1]]";

fn value(text: &str) -> Value {
    serde_json::from_str(text).unwrap()
}

/// The status, and the field the problem names (empty for a success).
async fn status_and_field(path: &str, body: &str) -> (u16, String) {
    let a = oneshot(&Config::default(), json_post(path, body)).await;
    let field = if a.status >= 400 {
        a.problem()["errors"][0]["field"]
            .as_str()
            .unwrap_or("")
            .to_string()
    } else {
        String::new()
    };
    (a.status, field)
}

#[tokio::test]
async fn the_most_specific_accept_range_decides_and_q_0_refuses() {
    let body = json!({"g0": value(ROTATION)}).to_string();
    let ask = |accept: &'static str| {
        let mut r = json_post("/collineation-path", &body);
        r.headers_mut().insert("accept", accept.parse().unwrap());
        r
    };
    let config = Config::default();
    let refused = oneshot(&config, ask("text/*;q=0.9, text/csv;q=0")).await;
    assert_eq!(refused.status, 406);
    assert_eq!(
        refused.problem()["type"],
        "urn:servopath:problem:not-acceptable"
    );
    let json = oneshot(&config, ask("*/*;q=0.5, text/csv;q=0")).await;
    assert_eq!(json.status, 200);
    assert_eq!(json.headers["content-type"], "application/json");
    let csv = oneshot(&config, ask("text/*;q=0.9, application/json;q=0.5")).await;
    assert_eq!(csv.headers["content-type"], "text/csv; charset=utf-8");
}

#[tokio::test]
async fn integral_floats_are_integers_and_other_floats_are_not() {
    let g0 = value(ROTATION);
    let ok = post(
        Via::App(&Config::default()),
        "/collineation-path",
        JSON,
        &json!({"g0": g0, "samples": 3.0}),
    )
    .await;
    assert_eq!(ok.status, 200);
    assert_eq!(ok.json()["samples"].as_array().unwrap().len(), 3);
    for bad in [json!(3.5), json!(-2), json!(-2.0), json!(1e300)] {
        let body = json!({"g0": g0, "samples": bad}).to_string();
        let (status, field) = status_and_field("/collineation-path", &body).await;
        assert_eq!(status, 422, "{bad}");
        assert!(field == "samples", "{bad}: {field}");
    }
    // A non-coplanar target with its virtual plane named by integral floats.
    let mut rng = Rng::new(23);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 4, 8);
    let body = json!({
        "points": points_json(&scene, &xs),
        "k": mat_json(&scene.k),
        "plane_points": [0.0, 1.0, 2.0],
    });
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &body,
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    assert_eq!(a.json()["plane_points"], json!([0, 1, 2]));
    let mut bad = body.clone();
    bad["plane_points"] = json!([0.0, 1.5, 2.0]);
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &bad,
    )
    .await;
    assert_eq!(
        (a.status, &a.problem()["errors"][0]["field"]),
        (422, &json!("plane_points[1]"))
    );
}

#[tokio::test]
async fn the_offending_key_or_entry_is_named() {
    let g0 = ROTATION;
    let duplicate = format!(r#"{{"g0": {g0}, "samples": 3, "g0": {g0}}}"#);
    assert_eq!(
        status_and_field("/collineation-path", &duplicate).await,
        (422, "g0".to_string())
    );
    let huge_skew =
        format!(r#"{{"g0": {g0}, "k": [[800.0,1e300,320.0],[0.0,800.0,240.0],[0.0,0.0,1.0]]}}"#);
    assert_eq!(
        status_and_field("/collineation-path", &huge_skew).await,
        (422, "k".to_string())
    );
    let huge_centre =
        format!(r#"{{"g0": {g0}, "k_hat": [[800.0,0.0,1e300],[0.0,800.0,240.0],[0.0,0.0,1.0]]}}"#);
    assert_eq!(
        status_and_field("/validate", &huge_centre).await,
        (422, "k_hat".to_string())
    );
}

#[tokio::test]
async fn details_quote_little_of_the_callers_input() {
    let long = "x".repeat(900_000);
    let body = format!(r#"{{"g0": {ROTATION}, "motion": "{long}"}}"#);
    let a = oneshot(&Config::default(), json_post("/collineation-path", &body)).await;
    assert_eq!(a.status, 422);
    assert!(a.body.len() < 2_000, "{} bytes of error", a.body.len());
    assert_eq!(a.problem()["errors"][0]["field"], "motion");
    let key = format!(r#"{{"g0": {ROTATION}, "{long}": 1}}"#);
    let a = oneshot(&Config::default(), json_post("/collineation-path", &key)).await;
    assert_eq!(a.status, 422);
    assert!(a.body.len() < 2_000, "{} bytes of error", a.body.len());
    let tiny = format!(r#"{{"g0": {ROTATION}, "times": [-1e-320]}}"#);
    let a = oneshot(&Config::default(), json_post("/collineation-path", &tiny)).await;
    let v = a.problem();
    assert_eq!(v["errors"][0]["field"], "times[0]");
    let detail = v["detail"].as_str().unwrap();
    assert!(detail.len() < 100, "{detail}");
    assert!(detail.contains("-1e-320"), "{detail}");
}

/// hyper refuses a request head it cannot parse before servopath sees it: that 400 has
/// no body (docs/API.md says so), and the connection is closed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_header_with_a_control_character_is_refused_by_hyper() {
    let server = spawn_default().await;
    let answer = raw_exchange(
        server.addr,
        b"GET /healthz HTTP/1.1\r\nhost: x\r\nx-bad: a\x01b\r\n\r\n",
    )
    .await;
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    server.stop().await;
}

#[tokio::test]
async fn validate_takes_g0_with_points_and_a_normal_hint() {
    let mut rng = Rng::new(31);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 8, 0);
    let g0 = mat_json(&(scene.collineation_at(0.0) * 2.0));
    let normal = json!([scene.normal.x, scene.normal.y, scene.normal.z]);
    let body = json!({
        "g0": g0,
        "points": points_json(&scene, &xs),
        "k_hat": mat_json(&scene.k),
        "normal_hint": normal,
    });
    let a = post(Via::App(&Config::default()), "/validate", JSON, &body).await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    let v = a.json();
    assert_eq!(v["probe"], "points");
    let settled = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "decomposition_unambiguous")
        .unwrap();
    assert_eq!(settled["ok"], true, "{settled}");
    let grid = post(
        Via::App(&Config::default()),
        "/validate",
        JSON,
        &json!({"g0": g0, "k_hat": mat_json(&scene.k), "normal_hint": normal}),
    )
    .await;
    assert_eq!(grid.status, 200);
    assert_eq!(grid.json()["probe"], "grid");
}

#[tokio::test]
async fn collineation_path_takes_an_epipole_to_choose_the_decomposition() {
    let mut rng = Rng::new(41);
    for _ in 0..5 {
        let scene = Scene::visible(&mut rng, Class::General);
        let e = scene.epipole() * -3.0;
        let body = json!({
            "g0": mat_json(&scene.collineation_at(0.0)),
            "k": mat_json(&scene.k),
            "epipole": [e.x, e.y, e.z],
        });
        let a = post(
            Via::App(&Config::default()),
            "/collineation-path",
            JSON,
            &body,
        )
        .await;
        assert_eq!(a.status, 200);
        let v = a.json();
        let d = &v["decomposition"];
        assert!(
            matches!(d["reason"].as_str(), Some("epipole" | "unique")),
            "{d}"
        );
        let n = &d["normal"];
        let dot = n[0].as_f64().unwrap() * scene.normal.x
            + n[1].as_f64().unwrap() * scene.normal.y
            + n[2].as_f64().unwrap() * scene.normal.z;
        assert!(dot > 0.999_999, "the true normal: {d}");
        assert!(
            v["warnings"].as_array().unwrap().is_empty(),
            "{}",
            v["warnings"]
        );
    }
}

#[tokio::test]
async fn a_ten_second_plan_at_one_kilohertz_in_seconds() {
    let g0 = value(ROTATION);
    let a = post(
        Via::App(&Config::default()),
        "/collineation-path",
        JSON,
        &json!({"g0": g0, "samples": 10_001, "duration_s": 10}),
    )
    .await;
    assert_eq!(a.status, 200);
    assert_eq!(a.json()["samples"].as_array().unwrap().len(), 10_001);
    let a = post(
        Via::App(&Config::default()),
        "/collineation-path",
        JSON,
        &json!({"g0": g0, "times_s": [0, 5, 10], "duration_s": 10}),
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    let v = a.json();
    let ts: Vec<(f64, f64)> = v["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["t"].as_f64().unwrap(), s["time_s"].as_f64().unwrap()))
        .collect();
    assert_eq!(ts, [(0.0, 0.0), (0.5, 5.0), (1.0, 10.0)]);
    let (status, field) = status_and_field(
        "/collineation-path",
        &json!({"g0": g0, "times_s": [0, 5, 10]}).to_string(),
    )
    .await;
    assert_eq!((status, field.as_str()), (422, "times_s"));
}

/// Every request example of the spec is answered 200 with no warning (the examples
/// Swagger UI's "Try it out" sends).
#[tokio::test]
async fn every_request_example_of_the_spec_plans_without_warnings() {
    let spec: Value = serde_json::from_str(&servopath::api::routes::openapi_json()).unwrap();
    let mut tried = 0;
    for (path, item) in spec["paths"].as_object().unwrap() {
        let Some(post) = item.get("post") else {
            continue;
        };
        let content = &post["requestBody"]["content"]["application/json"];
        let mut examples: Vec<Value> = Vec::new();
        if let Some(e) = content.get("example") {
            examples.push(e.clone());
        }
        if let Some(map) = content.get("examples").and_then(Value::as_object) {
            examples.extend(map.values().map(|e| e["value"].clone()));
        }
        // An example on the schema itself, as utoipa writes `#[schema(example)]`.
        if let Some(name) = content["schema"]["$ref"].as_str() {
            let name = name.rsplit('/').next().unwrap();
            if let Some(e) = spec["components"]["schemas"][name].get("example") {
                examples.push(e.clone());
            }
            if let Some(list) = spec["components"]["schemas"][name]["examples"].as_array() {
                examples.extend(list.iter().cloned());
            }
        }
        assert!(!examples.is_empty(), "{path} has no request example");
        for example in examples {
            let request = Request::post(path.as_str())
                .header("content-type", "application/json")
                .body(Body::from(example.to_string()))
                .unwrap();
            let a = oneshot(&Config::default(), request).await;
            assert_eq!(
                a.status,
                200,
                "{path} {example}: {}",
                String::from_utf8_lossy(&a.body)
            );
            let v = a.json();
            if let Some(warnings) = v.get("warnings") {
                assert_eq!(warnings, &json!([]), "{path} {example}");
            }
            tried += 1;
        }
    }
    assert!(tried >= 3, "{tried} examples");
}

/// The schema says that `samples`, `times` and `times_s` exclude each other, as the 422
/// of a request with two of them does.
#[tokio::test]
async fn the_schema_says_which_timing_fields_exclude_each_other() {
    let spec: Value = serde_json::from_str(&servopath::api::routes::openapi_json()).unwrap();
    for schema in [
        "CollineationPathRequest",
        "FeatureTrajectoriesRequest",
        "ValidateRequest",
    ] {
        let props = &spec["components"]["schemas"][schema]["properties"];
        for field in ["samples", "times"] {
            let text = props[field]["description"].as_str().unwrap_or("");
            let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(
                text.contains("Not with") || text.contains("at most one of"),
                "{schema}.{field}: {text}"
            );
        }
    }
    let (status, field) = status_and_field(
        "/collineation-path",
        r#"{"g0": [[1,0,0],[0,1,0],[0,0,1]], "samples": 5, "times": []}"#,
    )
    .await;
    assert_eq!((status, field.as_str()), (422, "times"));
}

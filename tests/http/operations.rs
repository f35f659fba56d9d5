//! The error table, limits, auth, request ids, metrics, docs, the spec and
//! graceful shutdown, over loopback.

use std::time::Duration;

use crate::support::http::{
    field, finish, half_sent_request, json_post, oneshot, post_raw, post_with, problem,
};
use crate::support::server::{spawn, spawn_binary, spawn_default, TestServer};
use serde_json::{json, Value};
use servopath::config::Config;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

const IDENTITY_ROT: &str = "[[0.9,-0.43589,0],[0.43589,0.9,0],[0,0,1]]";

/// The status of a /collineation-path request.
async fn plan_status(client: &reqwest::Client, server: &TestServer, body: &str) -> u16 {
    post_raw(client, server.url("/collineation-path"), body)
        .await
        .status()
        .as_u16()
}

fn rotation_g0() -> Value {
    serde_json::from_str(IDENTITY_ROT).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_row_of_the_error_table() {
    let server = spawn(Config {
        max_body_bytes: 4096,
        max_output: 20_000,
        ..Config::default()
    })
    .await;
    let c = reqwest::Client::new();
    let url = server.url("/collineation-path");
    let g0 = rotation_g0();

    // Not JSON: 400.
    let (s, _) = problem(post_raw(&c, url.clone(), "{\"g0\": [[1,0,").await).await;
    assert_eq!(s, 400);
    // Not of the schema: 422 naming the field.
    let (s, v) = problem(
        post_raw(
            &c,
            url.clone(),
            &json!({"g0": g0, "samples": "many"}).to_string(),
        )
        .await,
    )
    .await;
    assert_eq!((s, field(&v).as_str()), (422, "samples"));
    let (s, v) = problem(
        post_raw(
            &c,
            url.clone(),
            &json!({"g0": g0, "sampels": 5}).to_string(),
        )
        .await,
    )
    .await;
    assert_eq!(
        (s, field(&v).as_str()),
        (422, "sampels"),
        "a typo is refused, not ignored"
    );
    let (s, v) = problem(post_raw(&c, url.clone(), "{}").await).await;
    assert_eq!((s, field(&v).as_str()), (422, "g0"));
    let (s, v) = problem(
        post_raw(
            &c,
            url.clone(),
            &json!({"g0": [[1, 0], [0, 1]]}).to_string(),
        )
        .await,
    )
    .await;
    assert_eq!((s, field(&v).as_str()), (422, "g0[0]"));
    // Content-Type: 415.
    let r = c
        .post(url.clone())
        .header("content-type", "text/plain")
        .body(json!({"g0": g0}).to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(problem(r).await.0, 415);
    let r = c
        .post(url.clone())
        .body(json!({"g0": g0}).to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(problem(r).await.0, 415);
    // A compressed body: 415 saying which coding (RFC 7694), rather than "not JSON".
    let r = post_with(
        &c,
        url.clone(),
        ("content-encoding", "gzip"),
        vec![0x1f, 0x8b, 0x08, 0x00],
    )
    .await;
    let (s, v) = problem(r).await;
    assert_eq!(s, 415);
    assert!(
        v["detail"]
            .as_str()
            .unwrap()
            .contains("Content-Encoding: gzip"),
        "{v}"
    );
    let r = post_with(
        &c,
        url.clone(),
        ("content-encoding", "identity"),
        json!({"g0": g0}).to_string(),
    )
    .await;
    assert_eq!(r.status(), 200, "identity is no encoding");
    // A byte order mark before the JSON text is ignored (RFC 8259 §8.1).
    let r = post_raw(&c, url.clone(), &format!("\u{feff}{}", json!({"g0": g0}))).await;
    assert_eq!(r.status(), 200);
    // Larger than the limit: 413.
    let big = json!({"g0": g0, "times": vec![0.5; 2000]}).to_string();
    assert!(big.len() > 4096);
    assert_eq!(problem(post_raw(&c, url.clone(), &big).await).await.0, 413);
    // Sent in chunks, of no declared length: 413 once the limit is passed.
    let mut tcp = TcpStream::connect(server.addr).await.unwrap();
    tcp.write_all(
        format!(
            "POST /collineation-path HTTP/1.1\r\nhost: servopath\r\nconnection: close\r\n\
             content-type: application/json\r\ntransfer-encoding: chunked\r\n\r\n\
             {:x}\r\n{big}\r\n0\r\n\r\n",
            big.len()
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let mut answer = String::new();
    let _ = tcp.read_to_string(&mut answer).await;
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("--max-body-bytes"), "{answer}");

    // A number JSON cannot hold as a finite f64.
    let (s, v) = problem(
        post_raw(
            &c,
            url.clone(),
            r#"{"g0": [[1, 0, 1e400], [0, 1, 0], [0, 0, 1]]}"#,
        )
        .await,
    )
    .await;
    assert_eq!(s, 422, "{v}");
    assert_eq!(field(&v), "g0[0][2]", "{v}");
    // 422 with a detail a person can act on.
    let cases: Vec<(Value, &str, &str)> = vec![
        (
            json!({"g0": [[1, 2, 3], [2, 4, 6], [0, 0, 1]]}),
            "g0",
            "singular",
        ),
        (
            json!({"g0": g0, "k": [[800, 0, 320], [1, 800, 240], [0, 0, 1]]}),
            "k",
            "upper triangular",
        ),
        (
            json!({"g0": g0, "k": [[-800, 0, 320], [0, 800, 240], [0, 0, 1]]}),
            "k",
            "focal",
        ),
        (
            json!({"g0": g0, "times": [0.0, 1.5]}),
            "times[1]",
            "outside",
        ),
        (
            json!({"g0": g0, "times": [0.0, 1.0], "samples": 3}),
            "times",
            "give one of",
        ),
        (json!({"g0": g0, "samples": 1}), "samples", "at least 2"),
        (json!({"g0": g0, "samples": 100_002}), "samples", "at most"),
        (json!({"g0": g0, "motion": "general"}), "k", "intrinsics"),
        (
            json!({"g0": g0, "motion": "sideways"}),
            "motion",
            "unknown variant",
        ),
        (json!({"g0": g0, "duration_s": -1}), "duration_s", "> 0"),
        (json!({"g0": g0, "tolerance": 2}), "tolerance", "(0, 1)"),
        (
            json!({"g0": [[1.2, 0.1, 30], [0.05, 0.9, -12], [0.0002, 0.0001, 1]]}),
            "motion",
            "needs the intrinsics",
        ),
    ];
    for (body, expected_field, words) in cases {
        let (s, v) = problem(post_raw(&c, url.clone(), &body.to_string()).await).await;
        assert_eq!(s, 422, "{body}: {v}");
        assert_eq!(field(&v), expected_field, "{body}: {v}");
        assert!(v["detail"].as_str().unwrap().contains(words), "{body}: {v}");
    }
    // Points: too few, degenerate, output over the limit.
    let url_f = server.url("/feature-trajectories");
    let p = |a: [f64; 2], b: [f64; 2]| json!({"initial": a, "desired": b});
    let three =
        json!({"points": [p([0., 0.], [0., 0.]), p([1., 0.], [1., 0.]), p([0., 1.], [0., 1.])]});
    let (s, v) = problem(post_raw(&c, url_f.clone(), &three.to_string()).await).await;
    assert_eq!((s, field(&v).as_str()), (422, "points"));
    let line: Vec<Value> = (0..6)
        .map(|i| {
            p(
                [i as f64 * 3.0, (i * i) as f64],
                [i as f64 * 10.0, i as f64 * 5.0 + 1.0],
            )
        })
        .collect();
    let (s, v) =
        problem(post_raw(&c, url_f.clone(), &json!({"points": line}).to_string()).await).await;
    assert_eq!(s, 422);
    assert!(v["detail"].as_str().unwrap().contains("collinear"), "{v}");
    let four: Vec<Value> = [[0., 0.], [100., 0.], [0., 100.], [100., 100.]]
        .iter()
        .map(|&a| p(a, a))
        .collect();
    let (s, v) = problem(
        post_raw(
            &c,
            url_f.clone(),
            &json!({"points": four, "samples": 10000}).to_string(),
        )
        .await,
    )
    .await;
    assert_eq!((s, field(&v).as_str()), (422, "samples"), "{v}");
    let (s, v) = problem(
        post_raw(
            &c,
            server.url("/validate"),
            &json!({"k_hat": [[800, 0, 320], [0, 800, 240], [0, 0, 1]]}).to_string(),
        )
        .await,
    )
    .await;
    assert_eq!((s, field(&v).as_str()), (422, "g0"));
    // Unknown route, wrong method, unacceptable Accept.
    assert_eq!(
        problem(c.get(server.url("/nope")).send().await.unwrap())
            .await
            .0,
        404
    );
    assert_eq!(
        problem(c.get(url.clone()).send().await.unwrap()).await.0,
        405
    );
    let r = post_with(
        &c,
        url.clone(),
        ("accept", "image/png"),
        json!({"g0": g0}).to_string(),
    )
    .await;
    assert_eq!(problem(r).await.0, 406);
    // /validate answers JSON only.
    let r = post_with(
        &c,
        server.url("/validate"),
        ("accept", "text/csv"),
        json!({"g0": g0, "k_hat": [[800, 0, 320], [0, 800, 240], [0, 0, 1]]}).to_string(),
    )
    .await;
    assert_eq!(problem(r).await.0, 406);
    server.stop().await;
}

/// Valid JSON of the wrong shape is a 422 naming the field, never a 400 "not valid JSON":
/// an array longer than its type (a point with three coordinates, a matrix with four
/// rows), with the length found, like an array that is too short; and a motion that is
/// not a string.
#[tokio::test]
async fn valid_json_of_the_wrong_shape_is_a_schema_error_naming_the_field() {
    // No socket needed: the app answers in process.
    let config = Config::default();
    let g0 = rotation_g0();
    let k = json!([[800, 0, 320], [0, 800, 240], [0, 0, 1]]);
    let p = |a: Value, b: Value| json!({"initial": a, "desired": b});
    let square: Vec<Value> = [[0., 0.], [100., 0.], [0., 100.], [100., 100.], [50., 20.]]
        .iter()
        .map(|&a| p(json!(a), json!(a)))
        .collect();
    let mut long_point = square.clone();
    long_point[1] = p(json!([100, 0, 1]), json!([100, 0]));
    let cases: Vec<(&str, Value, &str, usize)> = vec![
        (
            "/collineation-path",
            json!({"g0": [[1, 0, 0, 0], [0, 1, 0], [0, 0, 1]]}),
            "g0[0]",
            4,
        ),
        (
            "/collineation-path",
            json!({"g0": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]]}),
            "g0",
            4,
        ),
        (
            "/collineation-path",
            json!({"g0": g0, "normal_hint": [0, 0, 1, 0, 0]}),
            "normal_hint",
            5,
        ),
        (
            "/feature-trajectories",
            json!({"points": long_point}),
            "points[1].initial",
            3,
        ),
        (
            "/feature-trajectories",
            json!({"points": square, "image_size": [640, 480, 3]}),
            "image_size",
            3,
        ),
        (
            "/feature-trajectories",
            json!({"points": square, "plane_points": [0, 1, 2, 3]}),
            "plane_points",
            4,
        ),
        (
            "/feature-trajectories",
            json!({"points": square, "epipole": [1, 2, 1, 1]}),
            "epipole",
            4,
        ),
        (
            "/validate",
            json!({"g0": g0, "k_hat": k, "references": [[[800, 0, 320, 0], [0, 800, 240], [0, 0, 1]]]}),
            "references[0][0]",
            4,
        ),
    ];
    for (path, body, expected_field, len) in cases {
        let a = oneshot(&config, json_post(path, &body.to_string())).await;
        let (s, v) = (a.status, a.problem());
        assert_eq!(
            (s, field(&v).as_str()),
            (422, expected_field),
            "{body}: {v}"
        );
        let detail = v["detail"].as_str().unwrap();
        assert!(
            detail.contains(&format!(
                "invalid length {len}, expected an array of length"
            )),
            "{body}: {v}"
        );
    }
    // A motion of the wrong type is a schema error too; null is "not given".
    let url = "/collineation-path";
    for motion in [json!(1), json!(true), json!([]), json!({})] {
        let body = json!({"g0": g0, "motion": motion});
        let a = oneshot(&config, json_post(url, &body.to_string())).await;
        let (s, v) = (a.status, a.problem());
        assert_eq!((s, field(&v).as_str()), (422, "motion"), "{body}: {v}");
        let detail = v["detail"].as_str().unwrap();
        assert!(detail.contains("invalid type"), "{body}: {v}");
        assert!(
            detail.contains("`auto`, `rotation`, `translation`, `general`"),
            "{body}: {v}"
        );
    }
    let r = oneshot(
        &config,
        json_post(url, &json!({"g0": g0, "motion": null}).to_string()),
    )
    .await;
    assert_eq!(r.status, 200);
    let v = r.json();
    assert_eq!(
        v["motion"], "rotation",
        "null asks for auto, which finds the rotation"
    );
    // The right lengths still plan.
    let body = json!({"points": square, "image_size": [640, 480]}).to_string();
    let r = oneshot(&config, json_post("/feature-trajectories", &body)).await;
    assert_eq!(r.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrency_limit_sheds_with_503_and_retry_after() {
    let server = spawn(Config {
        concurrency_limit: 1,
        ..Config::default()
    })
    .await;
    let c = reqwest::Client::new();
    let body = json!({"g0": rotation_g0()}).to_string();
    let (held, rest) = half_sent_request(server.addr, "/collineation-path", &body).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let r = post_raw(&c, server.url("/collineation-path"), &body).await;
    assert_eq!(r.headers()["retry-after"], "1");
    assert_eq!(problem(r).await.0, 503);
    // Health stays open while the planning slot is taken.
    assert_eq!(
        c.get(server.url("/healthz")).send().await.unwrap().status(),
        200
    );
    let answer = finish(held, &rest).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert_eq!(plan_status(&c, &server, &body).await, 200);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_timeout_answers_503() {
    let server = spawn(Config {
        request_timeout_s: 0.3,
        concurrency_limit: 1,
        ..Config::default()
    })
    .await;
    let body = json!({"g0": rotation_g0()}).to_string();
    let (held, _rest) = half_sent_request(server.addr, "/collineation-path", &body).await;
    let mut held = held;
    let mut out = String::new();
    tokio::time::timeout(Duration::from_secs(5), held.read_to_string(&mut out))
        .await
        .unwrap()
        .unwrap();
    assert!(out.starts_with("HTTP/1.1 503"), "{out}");
    assert!(
        out.contains("application/problem+json")
            && out.to_ascii_lowercase().contains("retry-after"),
        "{out}"
    );
    // The timed-out request gave its only slot back.
    let c = reqwest::Client::new();
    assert_eq!(plan_status(&c, &server, &body).await, 200);
    server.stop().await;
}

#[tokio::test]
async fn bearer_token_guards_the_planning_endpoints_only() {
    let config = Config {
        auth_token: Some("s3cret-token".into()),
        ..Config::default()
    };
    let body = json!({"g0": rotation_g0()}).to_string();
    let with_auth = |path: &str, auth: &str| {
        let mut request = json_post(path, &body);
        request
            .headers_mut()
            .insert("authorization", auth.parse().unwrap());
        request
    };
    for path in ["/collineation-path", "/feature-trajectories", "/validate"] {
        let r = oneshot(&config, json_post(path, &body)).await;
        assert_eq!(r.headers["www-authenticate"], "Bearer");
        assert_eq!((r.status, &r.problem()["status"]), (401, &json!(401)));
        for wrong in ["Bearer s3cret-tokeN", "Basic s3cret-token", "Bearer"] {
            let r = oneshot(&config, with_auth(path, wrong)).await;
            assert_eq!(r.status, 401, "{wrong}");
        }
    }
    // The scheme's name in any case (RFC 9110 §11.1).
    for right in [
        "Bearer s3cret-token",
        "bearer s3cret-token",
        "BEARER s3cret-token",
    ] {
        let r = oneshot(&config, with_auth("/collineation-path", right)).await;
        assert_eq!(r.status, 200, "{right}");
    }
    for path in ["/healthz", "/readyz", "/metrics", "/openapi.json"] {
        let get = axum::http::Request::get(path)
            .body(axum::body::Body::empty())
            .unwrap();
        assert_eq!(oneshot(&config, get).await.status, 200, "{path}");
    }
    // Off: open.
    let r = oneshot(&Config::default(), json_post("/collineation-path", &body)).await;
    assert_eq!(r.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_ids_metrics_docs_and_spec() {
    let server = spawn_default().await;
    let c = reqwest::Client::new();
    let body = json!({"g0": rotation_g0()}).to_string();
    let r = post_raw(&c, server.url("/collineation-path"), &body).await;
    let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    assert_eq!(id.len(), 36, "a generated UUID: {id}");
    let r = c
        .get(server.url("/nope"))
        .header("x-request-id", "cell-7-req-42")
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.headers()["x-request-id"],
        "cell-7-req-42",
        "taken from the request, on errors too"
    );
    let _ = post_raw(&c, server.url("/collineation-path"), "{").await;

    let metrics = c
        .get(server.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains(
            r#"servopath_http_requests_total{route="/collineation-path",status="200"} 1"#
        ),
        "{metrics}"
    );
    assert!(
        metrics.contains(
            r#"servopath_http_requests_total{route="/collineation-path",status="400"} 1"#
        ),
        "{metrics}"
    );
    assert!(
        metrics.contains(r#"servopath_http_requests_total{route="other",status="404"} 1"#),
        "{metrics}"
    );
    assert!(metrics.contains("servopath_http_request_duration_seconds_bucket{route=\"/collineation-path\",status=\"200\",le=\"0.005\"}"), "{metrics}");
    assert!(metrics.contains("# TYPE servopath_http_request_duration_seconds histogram"));
    // Read between requests: no work in flight, none of the work budget held.
    assert!(metrics.contains("servopath_work_in_flight 0"), "{metrics}");
    assert!(
        metrics.contains("servopath_work_budget_held_bytes 0"),
        "{metrics}"
    );

    let docs = c.get(server.url("/docs/")).send().await.unwrap();
    assert_eq!(docs.status(), 200);
    let html = docs.text().await.unwrap();
    assert!(html.to_lowercase().contains("swagger"), "{html}");
    let init = c
        .get(server.url("/docs/swagger-initializer.js"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(init.contains("/openapi.json"), "{init}");
    let bundle = c
        .get(server.url("/docs/swagger-ui-bundle.js"))
        .send()
        .await
        .unwrap();
    assert_eq!(bundle.status(), 200, "Swagger UI is served from the binary");

    let served: Value = c
        .get(server.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let committed: Value =
        serde_json::from_str(include_str!("../../openapi/openapi.json")).unwrap();
    assert_eq!(served, committed, "openapi/openapi.json is stale: regenerate with `cargo run -- openapi > openapi/openapi.json`");
    assert_eq!(served["openapi"], "3.1.0");
    let generated: Value = serde_json::from_str(&servopath::api::routes::openapi_json()).unwrap();
    assert_eq!(generated, committed);
    // Fixed-size arrays keep their length in the schema.
    let m = &served["components"]["schemas"]["Matrix3"];
    assert_eq!(m["minItems"], 3);
    assert_eq!(m["items"]["$ref"], "#/components/schemas/MatrixRow");
    let row = &served["components"]["schemas"]["MatrixRow"];
    assert_eq!((&row["minItems"], &row["maxItems"]), (&json!(3), &json!(3)));
    assert!(
        served["paths"]["/feature-trajectories"]["post"]["responses"]["200"]["content"]
            ["image/svg+xml"]
            .is_object()
    );
    // Every planning operation documents every problem status it can answer.
    for path in ["/collineation-path", "/feature-trajectories", "/validate"] {
        let responses = &served["paths"][path]["post"]["responses"];
        for status in ["400", "401", "406", "413", "415", "422", "503"] {
            assert!(
                responses[status]["content"]["application/problem+json"].is_object(),
                "{path} does not document {status}"
            );
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_finishes_the_request_in_flight_and_exits_cleanly() {
    let (mut guard, addr) = spawn_binary(&["--log-format", "json"]);
    let body = json!({"g0": rotation_g0(), "samples": 5}).to_string();
    let (held, rest) = half_sent_request(addr, "/collineation-path", &body).await;
    // Time for the server to accept the connection and read the request's head: a
    // connection it has not yet read anything of counts as idle and closes at once.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let child = &mut guard.0;
    let status = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(
        child.try_wait().unwrap().is_none(),
        "still running while a request is in flight"
    );
    let answer = finish(held, &rest).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(answer.contains("\"motion\":\"rotation\""));
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let exit = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no exit within 10 s of SIGTERM"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(exit.success(), "clean exit: {exit:?}");
    // New connections are refused once it has stopped.
    assert!(TcpStream::connect(addr).await.is_err());
}

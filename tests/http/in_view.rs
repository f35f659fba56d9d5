//! `keep_in_view` and `limits` over HTTP: the constraint report, the camera poses and depth
//! ratios of the constrained path, the picture, and the 422s that say what to fix.

use crate::support::http::{json_post, oneshot, post, Via, JSON};
use crate::support::json::{mat_json, points_json};
use crate::support::scene::{leaving_view, Rng, Scene, V3};
use serde_json::{json, Value};
use servopath::config::Config;

const MARGIN: f64 = 10.0;

fn body(scene: &Scene, xs: &[V3]) -> Value {
    json!({
        "points": points_json(scene, xs),
        "k": mat_json(&scene.k),
        "motion": "general",
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z],
        "image_size": [scene.width, scene.height],
        "samples": 41,
    })
}

fn number(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[tokio::test]
async fn a_constrained_answer_reports_its_cost_and_stays_in_view() {
    let mut rng = Rng::new(3);
    let (scene, xs) = leaving_view(&mut rng, MARGIN, 8, true);
    let mut req = body(&scene, &xs);
    let plain = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &req,
    )
    .await;
    assert_eq!(plain.status, 200);
    let plain = plain.json();
    assert_eq!(
        plain["visibility"]["inside"], false,
        "the optimal path leaves the image"
    );
    assert!(plain.get("constraint").is_none());
    req["keep_in_view"] = json!({"margin_px": MARGIN});
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &req,
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    let v = a.json();
    let c = &v["constraint"];
    assert_eq!(c["active"], true);
    assert!(number(&c["cost_ratio"]) >= 1.0);
    assert!(number(&c["min_margin_px"]) >= MARGIN);
    assert_eq!(v["visibility"]["inside"], true);
    assert!(number(&v["visibility"]["min_margin_px"]) >= MARGIN);
    let samples = v["samples"].as_array().unwrap();
    let camera = v["camera"].as_array().unwrap();
    assert_eq!(samples.len(), 41);
    assert_eq!(camera.len(), 41);
    // The ends are the two images, and every sample carries its depth ratios.
    for (j, p) in points_json(&scene, &xs).iter().enumerate() {
        for (s, which) in [(&samples[0], "initial"), (&samples[40], "desired")] {
            for c in 0..2 {
                let got = number(&s["points"][j][c]);
                let want = number(&p[which][c]);
                assert!((got - want).abs() < 1e-6, "{which} {j}: {got} {want}");
            }
        }
        assert!((number(&samples[40]["depth_ratios"][j]) - 1.0).abs() < 1e-9);
    }
    // The same request in CBOR decodes to the same answer.
    let cbor = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        "application/cbor",
        &req,
    )
    .await;
    assert_eq!(cbor.status, 200);
    let decoded: Value = minicbor_serde::from_slice(&cbor.body).unwrap();
    assert_eq!(decoded, v);
    // The picture draws the optimal path under the constrained one, and the margin.
    let svg = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        "image/svg+xml",
        &req,
    )
    .await;
    assert_eq!(svg.status, 200);
    let text = String::from_utf8(svg.body).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let count = |class: &str| {
        doc.descendants()
            .filter(|n| n.attribute("class") == Some(class))
            .count()
    };
    assert_eq!(count("optimal"), xs.len());
    assert_eq!(count("trajectory"), xs.len());
    assert_eq!(count("margin-border"), 1);
}

#[tokio::test]
async fn what_keep_in_view_and_limits_need_is_said_in_a_422() {
    let mut rng = Rng::new(4);
    let (scene, xs) = leaving_view(&mut rng, MARGIN, 6, true);
    let base = body(&scene, &xs);
    let cases: Vec<(Value, &str, &str)> = vec![
        {
            let mut b = base.clone();
            b["keep_in_view"] = json!({"margin_px": MARGIN});
            b.as_object_mut().unwrap().remove("image_size");
            (b, "keep_in_view", "image_size")
        },
        {
            let mut b = base.clone();
            b["keep_in_view"] = json!({"margin_px": MARGIN});
            b.as_object_mut().unwrap().remove("k");
            (b, "keep_in_view", "`k`")
        },
        {
            // The desired image is 10 % inside: a margin of a third of the image is not.
            let mut b = base.clone();
            b["keep_in_view"] = json!({"margin_px": scene.width.min(scene.height) / 2.5});
            (b, "keep_in_view", "in the desired image points")
        },
        {
            let mut b = base.clone();
            b["keep_in_view"] = json!({"margin_px": -1});
            (b, "keep_in_view.margin_px", "≥ 0")
        },
        {
            let mut b = base.clone();
            b["limits"] = json!({"max_pixel_speed": 100});
            b["duration_s"] = json!(2);
            (b, "limits", "not both")
        },
        {
            let mut b = base.clone();
            b["limits"] = json!({"max_rotation_speed": 0});
            (b, "limits.max_rotation_speed", "> 0")
        },
        {
            let mut b = base.clone();
            b["limits"] = json!({});
            (b, "limits", "at least one")
        },
    ];
    for (b, field, says) in cases {
        let a = post(
            Via::App(&Config::default()),
            "/feature-trajectories",
            JSON,
            &b,
        )
        .await;
        assert_eq!(
            a.status,
            422,
            "{field}: {}",
            String::from_utf8_lossy(&a.body)
        );
        let p = a.problem();
        let text = p.to_string();
        assert!(
            text.contains(field) && text.contains(says),
            "{field}: {text}"
        );
    }
    // /collineation-path has no points: a pixel limit there is refused, a camera one is
    // answered with the duration it chose.
    let g0 = scene.collineation_at(0.0);
    let path = json!({"g0": mat_json(&g0), "k": mat_json(&scene.k), "motion": "general",
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z], "samples": 5});
    let mut pixel = path.clone();
    pixel["limits"] = json!({"max_pixel_speed": 100});
    let a = oneshot(
        &Config::default(),
        json_post("/collineation-path", &pixel.to_string()),
    )
    .await;
    assert_eq!(a.status, 422);
    assert!(a.problem().to_string().contains("max_pixel_speed"));
    let mut camera = path.clone();
    camera["limits"] = json!({"max_rotation_speed": 0.25});
    let a = oneshot(
        &Config::default(),
        json_post("/collineation-path", &camera.to_string()),
    )
    .await;
    assert_eq!(a.status, 200);
    let v = a.json();
    assert_eq!(v["limits"]["binding"], "max_rotation_speed");
    let want = 1.5 * scene.r0.norm() / 0.25;
    assert!(
        (number(&v["limits"]["duration_s"]) - want).abs() < 1e-6 * want,
        "{v}"
    );
    assert_eq!(v["samples"][4]["time_s"], v["limits"]["duration_s"]);
}

#[tokio::test]
async fn uncertainty_is_answered_from_the_noise_of_the_matches_or_refused_naming_why() {
    use crate::support::scene::Class;
    let mut rng = Rng::new(8);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 12, 0);
    let mut req = body(&scene, &xs);
    // Half a pixel of noise on the desired image.
    for p in req["points"].as_array_mut().unwrap() {
        for c in 0..2 {
            let v = number(&p["desired"][c]) + 0.5 * rng.gauss();
            p["desired"][c] = json!(v);
        }
    }
    req["samples"] = json!(5);
    req["uncertainty"] = json!(true);
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &req,
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    let v = a.json();
    let u = &v["uncertainty"];
    assert_eq!(u["noise_px"], v["plane_evidence"]["noise_px"]);
    let cov = u["covariances"].as_array().unwrap();
    assert_eq!(cov.len(), 5);
    assert_eq!(cov[2].as_array().unwrap().len(), 12);
    // Positive definite mid-path.
    let [a_, b_, c_] = [0, 1, 2].map(|i| number(&cov[2][0][i]));
    assert!(a_ > 0.0 && c_ > 0.0 && a_ * c_ > b_ * b_);
    assert_eq!(u["camera_sigma"].as_array().unwrap().len(), 5);
    // Too few points to see the noise.
    let few = body(&scene, &xs[..6]);
    let mut few = few;
    few["uncertainty"] = json!(true);
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &few,
    )
    .await;
    assert_eq!(a.status, 422);
    assert!(a.problem().to_string().contains("noise_px"));
    // The tracker's noise given: six points are enough.
    few["noise_px"] = json!(0.5);
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &few,
    )
    .await;
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    let v = a.json();
    assert_eq!(v["plane_evidence"]["test"], "chi_square");
    assert_eq!(v["uncertainty"]["noise_px"], 0.5);
    few["noise_px"] = json!(-1.0);
    let a = post(
        Via::App(&Config::default()),
        "/feature-trajectories",
        JSON,
        &few,
    )
    .await;
    assert_eq!(a.status, 422);
    assert_eq!(a.problem()["errors"][0]["field"], "noise_px");
}

/// A limit on a speed the path does not have (a rotation limit on a pure translation)
/// never binds: the 422 says so, and not that the path does not move.
#[tokio::test]
async fn a_limit_that_never_binds_is_named_as_such() {
    let k = json!([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]);
    let ask = |g0: Value| {
        let body = json!({"g0": g0, "k": k, "motion": "auto",
            "limits": {"max_rotation_speed": 0.5}, "samples": 3});
        async move {
            oneshot(
                &Config::default(),
                json_post("/collineation-path", &body.to_string()),
            )
            .await
        }
    };
    // G0 = I + t n*ᵀ in pixels: a pure translation.
    let a = ask(json!([
        [1.0, 0.0, 40.0],
        [0.0, 1.0, -20.0],
        [0.0, 0.0, 1.0]
    ]))
    .await;
    assert_eq!(a.status, 422, "{}", String::from_utf8_lossy(&a.body));
    let detail = a.problem()["detail"].as_str().unwrap().to_string();
    assert!(detail.contains("never bind"), "{detail}");
    assert!(!detail.contains("does not move"), "{detail}");
}

/// A request whose work alone needs more than the server's work budget is a 422 naming
/// what asks for most of it, before any of it is done.
#[tokio::test]
async fn a_request_over_the_work_budget_names_what_to_ask_less_of() {
    let mut rng = Rng::new(3);
    let (scene, xs) = leaving_view(&mut rng, MARGIN, 100, true);
    let mut req = body(&scene, &xs);
    req["keep_in_view"] = json!({"margin_px": MARGIN});
    let small = Config {
        work_budget_bytes: 1 << 20,
        ..Config::default()
    };
    let a = oneshot(&small, json_post("/feature-trajectories", &req.to_string())).await;
    assert_eq!(a.status, 422, "{}", String::from_utf8_lossy(&a.body));
    let v = a.problem();
    assert_eq!(v["errors"][0]["field"], "keep_in_view", "{v}");
    assert!(
        v["detail"]
            .as_str()
            .unwrap()
            .contains("--work-budget-bytes"),
        "{v}"
    );
    let a = oneshot(
        &Config::default(),
        json_post("/feature-trajectories", &req.to_string()),
    )
    .await;
    assert_eq!(a.status, 200);
}

//! The three endpoints over loopback, on ground-truth scenes.

use crate::support::json::{json_mat, json_vec, mat_json, points_json};

use crate::support::http::{post, Via, JSON};
use crate::support::scene::{rel, Class, Rng, Scene, M3};
use crate::support::server::spawn_default;
use serde_json::{json, Value};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn collineation_path_on_ground_truth() {
    let server = spawn_default().await;
    let client = reqwest::Client::new();
    let mut rng = Rng::new(41);
    for class in [Class::Rotation, Class::Translation, Class::General] {
        for _ in 0..10 {
            let scene = Scene::random(&mut rng, class);
            let lambda = rng.range(-5.0, 5.0);
            let mut body = json!({"g0": mat_json(&(scene.collineation_at(0.0) * lambda)), "samples": 21, "duration_s": 2.0});
            if class == Class::General {
                body["k"] = mat_json(&scene.k);
                body["normal_hint"] = json!([scene.normal.x, scene.normal.y, scene.normal.z]);
            }
            let (status, v) = post(
                Via::Socket(&client, &server.base),
                "/collineation-path",
                JSON,
                &body,
            )
            .await
            .status_and_json();
            assert_eq!(status, 200, "{v}");
            let expected = match class {
                Class::Rotation => "rotation",
                Class::Translation => "translation",
                Class::General => "general",
            };
            assert_eq!(v["motion"], expected);
            assert!((v["scale"].as_f64().unwrap() - lambda).abs() < 1e-9 * lambda.abs());
            let samples = v["samples"].as_array().unwrap();
            assert_eq!(samples.len(), 21);
            for s in samples {
                let t = s["t"].as_f64().unwrap();
                assert_eq!(s["time_s"].as_f64().unwrap(), t * 2.0);
                assert!(rel(&json_mat(&s["g"]), &scene.collineation_at(t)) < 1e-9);
                let rate = scene.collineation_rate(t) / 2.0;
                let scale = (scene.collineation_at(0.0) - M3::identity()).norm();
                assert!(
                    (json_mat(&s["g_dot"]) - rate).norm() / rate.norm().max(scale) < 1e-6,
                    "per-second Ġ"
                );
            }
            assert_eq!(json_mat(&samples[20]["g"]), M3::identity());
            if class == Class::General {
                let d = &v["decomposition"];
                assert_eq!(d["reason"], "normal_hint");
                assert!((json_vec(&d["normal"]) - scene.normal).norm() < 1e-8);
                assert!((json_vec(&d["translation"]) - scene.b0 / scene.distance).norm() < 1e-8);
                assert!(d["candidates"].as_array().unwrap().len() >= 2);
                let cam = v["camera"].as_array().unwrap();
                assert_eq!(cam.len(), 21);
                let centre = -(scene.rotation_at(0.5).transpose() * scene.translation_at(0.5))
                    / scene.distance;
                assert!((json_vec(&cam[10]["centre"]) - centre).norm() < 1e-8);
            } else {
                assert!(v.get("decomposition").is_none());
                assert!(v.get("camera").is_none(), "no camera without k");
            }
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn feature_trajectories_on_ground_truth() {
    let server = spawn_default().await;
    let client = reqwest::Client::new();
    let mut rng = Rng::new(42);
    for coplanar in [true, false] {
        for _ in 0..8 {
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = if coplanar {
                scene.points(&mut rng, 10, 0)
            } else {
                scene.points(&mut rng, 0, 12)
            };
            let points = points_json(&scene, &xs);
            let mut body = json!({"points": points, "k": mat_json(&scene.k), "samples": 11, "image_size": [scene.width, scene.height]});
            if coplanar {
                body["normal_hint"] = json!([scene.normal.x, scene.normal.y, scene.normal.z]);
            }
            let (status, v) = post(
                Via::Socket(&client, &server.base),
                "/feature-trajectories",
                JSON,
                &body,
            )
            .await
            .status_and_json();
            assert_eq!(status, 200, "{v}");
            assert_eq!(v["motion"], "general");
            assert_eq!(v["g0_source"], "estimated");
            assert_eq!(v["plane"], if coplanar { "coplanar" } else { "virtual" });
            assert_eq!(
                v["epipole_source"],
                if coplanar {
                    "decomposition"
                } else {
                    "estimated"
                }
            );
            assert_eq!(v["inliers"].as_array().unwrap().len(), xs.len());
            let g0 = json_mat(&v["g0"]);
            assert!(g0.iter().all(|x| x.is_finite()));
            for s in v["samples"].as_array().unwrap() {
                let t = s["t"].as_f64().unwrap();
                for (i, x) in xs.iter().enumerate() {
                    let truth = scene.project(x, t);
                    let p = &s["points"][i];
                    let e = (p[0].as_f64().unwrap() - truth[0])
                        .hypot(p[1].as_f64().unwrap() - truth[1]);
                    assert!(e < 1e-6, "point {i} at {t}: {e:e} px");
                    let rate = scene.project_rate(x, t);
                    let q = &s["velocities"][i];
                    let dv =
                        (q[0].as_f64().unwrap() - rate[0]).hypot(q[1].as_f64().unwrap() - rate[1]);
                    assert!(dv / rate[0].hypot(rate[1]).max(1.0) < 1e-4);
                }
            }
            let vis = &v["visibility"];
            assert!(
                vis["inside"].is_boolean()
                    && vis["min_margin_px"].is_number()
                    && vis["exits"].is_array()
            );
            assert_eq!(v["residual_px"].as_array().unwrap().len(), xs.len());
            assert_eq!(v["beta"].as_array().unwrap().len(), xs.len());
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn validate_measures_the_dependence_on_k_hat() {
    let server = spawn_default().await;
    let client = reqwest::Client::new();
    let mut rng = Rng::new(43);
    let scene = Scene::visible(&mut rng, Class::General);
    let body = json!({"g0": mat_json(&scene.collineation_at(0.0)), "k_hat": mat_json(&scene.k)});
    let (status, v) = post(Via::Socket(&client, &server.base), "/validate", JSON, &body)
        .await
        .status_and_json();
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["probe"], "grid");
    assert_eq!(v["invariant"], false);
    assert_eq!(v["cases"].as_array().unwrap().len(), 4);
    assert!(v["max_deviation_px"].as_f64().unwrap() > 0.01);
    assert!(v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .any(|c| c["name"] == "g0_finite_and_invertible"));
    // A pure rotation is exactly invariant (Proposition 1 never uses K).
    let rot = Scene::visible(&mut rng, Class::Rotation);
    let xs = rot.points(&mut rng, 6, 0);
    let points = points_json(&rot, &xs);
    let body = json!({"points": points, "k_hat": mat_json(&rot.k), "references": [mat_json(&(rot.k * 1.0))]});
    let (status, v) = post(Via::Socket(&client, &server.base), "/validate", JSON, &body)
        .await
        .status_and_json();
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["probe"], "points");
    assert_eq!(v["motion"], "rotation");
    assert_eq!(v["invariant"], true);
    server.stop().await;
}

/// Zeros are written `0.0` (CSV: `0`), never `-0.0`: no motion at all (Ġ inside (0, 1))
/// and a pure rotation's camera centre, where the arithmetic gives negative zeros.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zeros_are_written_without_a_sign() {
    let server = spawn_default().await;
    let client = reqwest::Client::new();
    let k = json!([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]);
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    let rotation = json!([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]);
    let identity = json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    for (body, motion) in [
        (json!({"g0": identity, "samples": 5}), "none"),
        (json!({"g0": rotation, "k": k, "samples": 5}), "rotation"),
    ] {
        let r = client
            .post(server.url("/collineation-path"))
            .json(&body)
            .send()
            .await
            .expect("request");
        assert_eq!(r.status(), 200);
        let text = r.text().await.expect("a body");
        let v: Value = serde_json::from_str(&text).expect("JSON");
        assert_eq!(v["motion"], motion);
        let zeros = text.matches("0.0,").count() + text.matches("0.0]").count();
        assert!(zeros > 10, "{text}");
        assert!(!text.contains("-0.0,") && !text.contains("-0.0]"), "{text}");

        let csv = client
            .post(server.url("/collineation-path"))
            .header("accept", "text/csv")
            .json(&body)
            .send()
            .await
            .expect("request")
            .text()
            .await
            .expect("a body");
        let cells: Vec<&str> = csv.lines().skip(1).flat_map(|l| l.split(',')).collect();
        assert!(cells.iter().filter(|c| **c == "0").count() > 10, "{csv}");
        assert!(!cells.contains(&"-0"), "{csv}");
    }
    server.stop().await;
}

/// `robust: {}` over HTTP: exact matches of a plane and two gross mismatches; the
/// threshold comes from the matches (reported with σ̂), the mismatches are flagged and
/// the plan is the truth. With six matches the noise cannot be estimated: a 422 naming
/// `robust.threshold_px`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robust_without_a_threshold_reports_the_one_it_derived() {
    let server = spawn_default().await;
    let client = reqwest::Client::new();
    let mut rng = Rng::new(43);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 14, 0);
    let mut points = points_json(&scene, &xs);
    for j in [3, 9] {
        let u = points[j]["initial"][0].as_f64().unwrap();
        points[j]["initial"][0] = json!(u + 40.0);
    }
    let body = json!({"points": points, "k": mat_json(&scene.k), "samples": 3,
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z], "robust": {}});
    let (status, v) = post(
        Via::Socket(&client, &server.base),
        "/feature-trajectories",
        JSON,
        &body,
    )
    .await
    .status_and_json();
    assert_eq!(status, 200, "{v}");
    let inliers: Vec<bool> = v["inliers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_bool().unwrap())
        .collect();
    assert_eq!(
        inliers,
        (0..14).map(|j| j != 3 && j != 9).collect::<Vec<_>>()
    );
    let threshold = v["robust"]["threshold_px"].as_f64().unwrap();
    let noise = v["robust"]["noise_px"].as_f64().unwrap();
    assert!(
        noise > 0.0 && noise < 0.01 && threshold < 0.05,
        "{}",
        v["robust"]
    );
    assert_eq!(v["robust"]["duplicates_merged"], 0);
    let mid = &v["samples"][1];
    for (i, x) in xs.iter().enumerate().filter(|(i, _)| inliers[*i]) {
        let truth = scene.project(x, mid["t"].as_f64().unwrap());
        let p = &mid["points"][i];
        let e = (p[0].as_f64().unwrap() - truth[0]).hypot(p[1].as_f64().unwrap() - truth[1]);
        assert!(e < 1e-6, "point {i}: {e:e} px");
    }
    // A match sent twice, as a detector's matches come: merged, and answered twice.
    let mut twice = body.clone();
    twice["points"]
        .as_array_mut()
        .unwrap()
        .push(points[5].clone());
    let (status, v) = post(
        Via::Socket(&client, &server.base),
        "/feature-trajectories",
        JSON,
        &twice,
    )
    .await
    .status_and_json();
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["robust"]["duplicates_merged"], 1);
    assert_eq!(v["inliers"].as_array().unwrap().len(), 15);
    assert_eq!(v["inliers"][14], true);
    assert_eq!(v["samples"][1]["points"][14], v["samples"][1]["points"][5]);
    let few =
        json!({"points": points_json(&scene, &xs[..6]), "k": mat_json(&scene.k), "robust": {}});
    let (status, v) = post(
        Via::Socket(&client, &server.base),
        "/feature-trajectories",
        JSON,
        &few,
    )
    .await
    .status_and_json();
    assert_eq!(status, 422, "{v}");
    assert!(v.to_string().contains("robust.threshold_px"), "{v}");
    server.stop().await;
}

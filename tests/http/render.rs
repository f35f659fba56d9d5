//! SVG pictures and CSV tables by content negotiation.

use crate::support::json::{mat_json, points_json};

use crate::support::http::{post, Via};
use crate::support::scene::{Class, Rng, Scene};
use crate::support::server::spawn_default;
use serde_json::{json, Value};

fn count(doc: &roxmltree::Document, tag: &str, class: &str) -> usize {
    doc.descendants()
        .filter(|n| n.has_tag_name(tag) && n.attribute("class") == Some(class))
        .count()
}

fn feature_body(rng: &mut Rng, image: bool) -> (Value, usize) {
    let scene = Scene::visible(rng, Class::Rotation);
    let xs = scene.points(rng, 7, 0);
    let points = points_json(&scene, &xs);
    let mut body = json!({"points": points, "samples": 13, "duration_s": 4.0});
    if image {
        body["image_size"] = json!([scene.width * 0.6, scene.height * 0.6]);
    }
    (body, xs.len())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trajectories_as_svg_and_csv() {
    let server = spawn_default().await;
    let c = reqwest::Client::new();
    let mut rng = Rng::new(51);
    let path = "/feature-trajectories";
    for image in [true, false] {
        let (body, n) = feature_body(&mut rng, image);
        let (status, ct, svg) = post(Via::Socket(&c, &server.base), path, "image/svg+xml", &body)
            .await
            .parts();
        assert_eq!((status, ct.as_str()), (200, "image/svg+xml"), "{svg}");
        let doc = roxmltree::Document::parse(&svg).expect("the SVG is well-formed XML");
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        assert_eq!(
            count(&doc, "polyline", "trajectory"),
            n,
            "one polyline per point"
        );
        assert_eq!(
            doc.descendants()
                .filter(|n| n.has_tag_name("polyline"))
                .count(),
            n
        );
        assert_eq!(count(&doc, "circle", "initial"), n);
        assert_eq!(count(&doc, "rect", "desired"), n);
        assert_eq!(
            count(&doc, "rect", "image-border"),
            usize::from(image),
            "border only when asked"
        );
        assert_eq!(count(&doc, "g", "legend"), 1);
        if image {
            let (_, _, j) = post(
                Via::Socket(&c, &server.base),
                path,
                "application/json",
                &body,
            )
            .await
            .parts();
            let v: Value = serde_json::from_str(&j).unwrap();
            let leaves = !v["visibility"]["exits"].as_array().unwrap().is_empty();
            assert_eq!(
                count(&doc, "path", "outside") > 0,
                leaves,
                "the stretch outside the image is highlighted"
            );
        }

        let (status, ct, csv) = post(Via::Socket(&c, &server.base), path, "text/csv", &body)
            .await
            .parts();
        assert_eq!((status, ct.as_str()), (200, "text/csv; charset=utf-8"));
        let (_, _, j) = post(
            Via::Socket(&c, &server.base),
            path,
            "application/json",
            &body,
        )
        .await
        .parts();
        let v: Value = serde_json::from_str(&j).unwrap();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next().unwrap(),
            "t,time_s,point,x,y,vx,vy,beta,inlier"
        );
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), 13 * n, "samples × points rows");
        for (r, row) in rows.iter().enumerate() {
            let (k, i) = (r / n, r % n);
            let s = &v["samples"][k];
            let num = |c: usize| row[c].parse::<f64>().unwrap();
            assert_eq!(num(0), s["t"].as_f64().unwrap());
            assert_eq!(num(1), s["time_s"].as_f64().unwrap());
            assert_eq!(row[2].parse::<usize>().unwrap(), i);
            assert_eq!(num(3), s["points"][i][0].as_f64().unwrap());
            assert_eq!(num(4), s["points"][i][1].as_f64().unwrap());
            assert_eq!(num(5), s["velocities"][i][0].as_f64().unwrap());
            assert_eq!(num(6), s["velocities"][i][1].as_f64().unwrap());
            assert_eq!(num(7), v["beta"][i].as_f64().unwrap());
            assert_eq!(row[8], v["inliers"][i].to_string());
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_trajectory_as_svg_and_path_as_csv() {
    let server = spawn_default().await;
    let c = reqwest::Client::new();
    let mut rng = Rng::new(52);
    let scene = Scene::visible(&mut rng, Class::General);
    let body = json!({"g0": mat_json(&scene.collineation_at(0.0)), "k": mat_json(&scene.k), "samples": 9,
                      "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z]});
    let path = "/collineation-path";
    let url = server.url(path);
    let (status, ct, svg) = post(Via::Socket(&c, &server.base), path, "image/svg+xml", &body)
        .await
        .parts();
    assert_eq!((status, ct.as_str()), (200, "image/svg+xml"), "{svg}");
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(
        count(&doc, "polyline", "camera-path"),
        3,
        "three orthographic views"
    );
    assert_eq!(
        count(&doc, "line", "optical-axis"),
        3 * 9,
        "the optical axis at every sample"
    );
    assert!(svg.contains("units of d*"));

    let (status, _, csv) = post(Via::Socket(&c, &server.base), path, "text/csv", &body)
        .await
        .parts();
    assert_eq!(status, 200);
    let (_, _, j) = post(
        Via::Socket(&c, &server.base),
        path,
        "application/json",
        &body,
    )
    .await
    .parts();
    let v: Value = serde_json::from_str(&j).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 2 + 18 + 9);
    assert_eq!(&header[..3], &["t", "q", "g00"]);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 9);
    for (k, row) in rows.iter().enumerate() {
        let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
        let s = &v["samples"][k];
        assert_eq!(cells[0], s["t"].as_f64().unwrap());
        assert_eq!(cells[2], s["g"][0][0].as_f64().unwrap());
        assert_eq!(cells[2 + 9 + 4], s["g_dot"][1][1].as_f64().unwrap());
        assert_eq!(
            cells[2 + 18 + 6],
            v["camera"][k]["centre"][0].as_f64().unwrap()
        );
    }
    // An SVG of the camera needs k; without it the Accept cannot be served.
    let no_k =
        json!({"g0": mat_json(&Scene::visible(&mut rng, Class::Rotation).collineation_at(0.0))});
    let (status, ct, detail) = post(Via::Socket(&c, &server.base), path, "image/svg+xml", &no_k)
        .await
        .parts();
    assert_eq!(
        (status, ct.as_str()),
        (406, "application/problem+json"),
        "{detail}"
    );
    assert!(detail.contains("needs `k`"));
    // JSON stays the default.
    let r = c.post(url).json(&no_k).send().await.unwrap();
    assert_eq!(r.headers()["content-type"], "application/json");
    server.stop().await;
}

/// A request of more than 20,000 point-samples is planned and written off the worker
/// (`api/answer.rs`, `compute`); its answer in each representation must be the one the
/// inline path gives. Each sample depends on its own t only, so the large request's
/// samples at some t must equal, number for number, a small request's at the same t.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn large_requests_answer_as_small_ones_in_every_representation() {
    let server = spawn_default().await;
    let c = reqwest::Client::new();
    let mut rng = Rng::new(77);
    let path = "/feature-trajectories";
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 40, 0);
    let n = xs.len();
    let points = points_json(&scene, &xs);
    // `times`, not `samples`: the work is counted from the list (600 × 40 = 24,000).
    let times: Vec<f64> = (0..600).map(|i| i as f64 / 599.0).collect();
    let k = mat_json(&scene.k);
    let large = json!({"points": points, "k": k, "times": times, "duration_s": 2.0});
    let picked = [0usize, 1, 298, 599];
    let small = json!({
        "points": points,
        "k": k,
        "times": picked.iter().map(|&i| times[i]).collect::<Vec<_>>(),
        "duration_s": 2.0,
    });

    let (status, ct, j) = post(
        Via::Socket(&c, &server.base),
        path,
        "application/json",
        &large,
    )
    .await
    .parts();
    assert_eq!((status, ct.as_str()), (200, "application/json"), "{j}");
    let large_v: Value = serde_json::from_str(&j).unwrap();
    let (status, _, j) = post(
        Via::Socket(&c, &server.base),
        path,
        "application/json",
        &small,
    )
    .await
    .parts();
    assert_eq!(status, 200, "{j}");
    let small_v: Value = serde_json::from_str(&j).unwrap();
    assert_eq!(large_v["samples"].as_array().unwrap().len(), 600);
    for (k, &i) in picked.iter().enumerate() {
        let (a, b) = (&large_v["samples"][i], &small_v["samples"][k]);
        assert_eq!(a["t"], times[i]);
        for key in ["t", "time_s", "points", "velocities"] {
            assert_eq!(a[key], b[key], "{key} at t = {}", times[i]);
        }
        assert_eq!(a["points"].as_array().unwrap().len(), n);
    }
    for key in [
        "beta",
        "g0",
        "inliers",
        "residual_px",
        "motion",
        "decomposition",
    ] {
        assert_eq!(large_v[key], small_v[key], "{key}");
    }

    let (status, ct, csv) = post(Via::Socket(&c, &server.base), path, "text/csv", &large)
        .await
        .parts();
    assert_eq!((status, ct.as_str()), (200, "text/csv; charset=utf-8"));
    assert_eq!(
        csv.lines().count(),
        1 + 600 * n,
        "a header, then samples × points rows"
    );
    let (status, ct, svg) = post(Via::Socket(&c, &server.base), path, "image/svg+xml", &large)
        .await
        .parts();
    assert_eq!((status, ct.as_str()), (200, "image/svg+xml"));
    let doc = roxmltree::Document::parse(&svg).expect("the SVG is well-formed XML");
    assert_eq!(count(&doc, "polyline", "trajectory"), n);
    server.stop().await;
}

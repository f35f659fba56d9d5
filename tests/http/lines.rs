//! Lines on /feature-trajectories: the answer against the projected 3-D lines, its CSV
//! and picture, the uncertainty of (ρ, θ), and the refusals that name the lines.

use crate::support::http::{post, Via, JSON};
use crate::support::json::{lines_json, mat_json, points_json};
use crate::support::scene::{Class, Rng, Scene, V3};
use serde_json::{json, Value};
use servopath::config::Config;

/// 3-D segments through pairs of the scene's points.
fn segments(scene: &Scene, rng: &mut Rng, count: usize, on_plane: bool) -> Vec<(V3, V3)> {
    let xs = if on_plane {
        scene.points(rng, 2 * count, 0)
    } else {
        scene.points(rng, 0, 2 * count)
    };
    xs.chunks(2).map(|p| (p[0], p[1])).collect()
}

/// The largest distance (px) of the projected segments' ends to the answer's lines.
fn worst_distance(scene: &Scene, segments: &[(V3, V3)], v: &Value) -> f64 {
    let mut worst: f64 = 0.0;
    for sample in v["samples"].as_array().unwrap() {
        let t = sample["t"].as_f64().unwrap();
        for (j, (a, b)) in segments.iter().enumerate() {
            let rho = sample["lines"][j][0].as_f64().unwrap();
            let theta = sample["lines"][j][1].as_f64().unwrap();
            for x in [a, b] {
                let [px, py] = scene.project(x, t);
                worst = worst.max((px * theta.cos() + py * theta.sin() - rho).abs());
            }
        }
    }
    worst
}

#[tokio::test]
async fn lines_off_the_plane_over_http_are_the_projected_truth() {
    let config = Config::default();
    let mut rng = Rng::new(3210);
    for _ in 0..5 {
        let scene = Scene::visible(&mut rng, Class::General);
        let xs = scene.points(&mut rng, 0, 10);
        let segs = segments(&scene, &mut rng, 3, false);
        let body = json!({
            "points": points_json(&scene, &xs),
            "lines": lines_json(&scene, &segs),
            "k": mat_json(&scene.k),
            "samples": 101,
            "duration_s": 2.0,
        });
        let (status, v) = post(Via::App(&config), "/feature-trajectories", JSON, &body)
            .await
            .status_and_json();
        assert_eq!(status, 200, "{v}");
        assert_eq!(v["plane"], "virtual");
        assert!(worst_distance(&scene, &segs, &v) < 1e-6);
        assert_eq!(v["line_beta"].as_array().unwrap().len(), 3);
        assert_eq!(v["line_inliers"], json!([true, true, true]));
        let s0 = &v["samples"][0];
        assert_eq!(s0["line_velocities"].as_array().unwrap().len(), 3);
        assert_eq!(s0["line_depth_ratios"].as_array().unwrap().len(), 3);
        assert!(s0["lines"]
            .as_array()
            .unwrap()
            .iter()
            .all(|l| l[0].as_f64().unwrap() >= 0.0));
    }
}

#[tokio::test]
async fn lines_alone_with_their_table_picture_and_uncertainty() {
    let config = Config::default();
    let mut rng = Rng::new(3211);
    let scene = Scene::visible(&mut rng, Class::General);
    let segs = segments(&scene, &mut rng, 4, true);
    let body = json!({
        "lines": lines_json(&scene, &segs),
        "k": mat_json(&scene.k),
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z],
        "samples": 11,
        "image_size": [scene.width, scene.height],
        "noise_px": 0.5,
        "uncertainty": true,
    });
    let (status, v) = post(Via::App(&config), "/feature-trajectories", JSON, &body)
        .await
        .status_and_json();
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["plane"], "coplanar");
    assert!(worst_distance(&scene, &segs, &v) < 1e-6);
    assert!(v.get("line_residual_px").is_some());
    // The covariance of (ρ, θ): positive, and nearly 0 at t = 1 where the line is given.
    let cov = &v["uncertainty"]["line_covariances"];
    assert_eq!(cov.as_array().unwrap().len(), 11);
    for c in cov[5].as_array().unwrap() {
        let (rr, rt, tt) = (
            c[0].as_f64().unwrap(),
            c[1].as_f64().unwrap(),
            c[2].as_f64().unwrap(),
        );
        assert!(
            rr > 0.0 && tt > 0.0 && rr * tt >= rt * rt * (1.0 - 1e-9),
            "{c}"
        );
    }
    // One CSV row per sample and point or line: here 11 × 4 line rows.
    let csv = post(
        Via::App(&config),
        "/feature-trajectories",
        "text/csv",
        &body,
    )
    .await;
    let text = csv.text();
    let mut rows = text.lines();
    assert_eq!(
        rows.next().unwrap(),
        "t,point,x,y,vx,vy,beta,inlier,line,rho,theta,rho_dot,theta_dot"
    );
    assert_eq!(rows.clone().count(), 44);
    assert!(rows.all(|r| r.split(',').count() == 13));
    // The picture draws each line at its start and goal.
    let svg = post(
        Via::App(&config),
        "/feature-trajectories",
        "image/svg+xml",
        &body,
    )
    .await
    .text();
    assert_eq!(svg.matches("class=\"line-desired\"").count(), 4);
    assert_eq!(svg.matches("class=\"line-initial\"").count(), 4);
}

#[tokio::test]
async fn line_problems_name_the_line() {
    let config = Config::default();
    let mut rng = Rng::new(3212);
    let scene = Scene::visible(&mut rng, Class::General);
    let xs = scene.points(&mut rng, 5, 0);
    let concurrent = [
        (xs[0], xs[1]),
        (xs[0], xs[2]),
        (xs[0], xs[3]),
        (xs[3], xs[4]),
    ];
    let cases = [
        (
            json!({"lines": lines_json(&scene, &concurrent)}),
            "lines",
            "meet in one point",
        ),
        (
            json!({"lines": [{"initial": [[1, 2], [1, 2]], "desired": [[1, 2], [5, 6]]}], "points": points_json(&scene, &xs[..4])}),
            "lines[0].initial",
            "coincide",
        ),
        (
            json!({"lines": lines_json(&scene, &concurrent[..2]), "points": points_json(&scene, &xs[..2])}),
            "lines",
            "2 points and 2 lines never",
        ),
        (
            json!({"lines": lines_json(&scene, &concurrent[..2])}),
            "lines",
            "at least 4 features",
        ),
    ];
    for (body, field, says) in cases {
        let (status, v) = post(Via::App(&config), "/feature-trajectories", JSON, &body)
            .await
            .status_and_json();
        assert_eq!(status, 422, "{v}");
        let text = v.to_string();
        assert!(text.contains(field) && text.contains(says), "{v}");
    }
}

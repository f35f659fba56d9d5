//! The cost of lines against points, as a ratio that holds on a shared machine: a planar
//! target of 40 points, and of 20 points + 20 lines (each line by two of its points in
//! each image), planned and sampled at 101 times; the two cases alternate in batches of
//! 20, and the medians of `rounds` batches are printed with their ratio (target ≤ 2).
//!
//!     cargo run --release --example lines_ratio -- 200

#[path = "../tests/support/scene.rs"]
#[allow(dead_code)]
mod scene;

use std::hint::black_box;
use std::time::Instant;

use nalgebra::Vector2;
use scene::{matches, Class, Rng, Scene, V3};
use servopath::geometry::estimation::lines::LineMatch;
use servopath::geometry::features::{self, FeatureInput};
use servopath::geometry::{Deadline, Intrinsics, MotionRequest, Times};

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let scene = Scene::visible(&mut Rng::new(7), Class::General);
    let k = Intrinsics::new(scene.k, "k").expect("K");
    let times = Times::evenly(101).expect("times");
    let xs = scene.points(&mut Rng::new(40), 80, 0);
    let (initial, desired) = matches(&scene, &xs);
    let px = |x: &V3, t: f64| Vector2::from(scene.project(x, t));
    let lines: Vec<LineMatch> = xs[40..]
        .chunks(2)
        .map(|p| {
            let at = |s: f64| p[0] + (p[1] - p[0]) * s;
            let initial = [px(&at(0.2), 0.0), px(&at(0.85), 0.0)];
            LineMatch::new(initial, [px(&p[0], 1.0), px(&p[1], 1.0)], 0).expect("a line")
        })
        .collect();
    let input = |n: usize, lines: &'static [LineMatch]| FeatureInput {
        initial: &initial[..n],
        desired: &desired[..n],
        lines,
        g0: None,
        epipole: None,
        k: Some(&k),
        motion: MotionRequest::Auto,
        normal_hint: Some(scene.normal),
        tolerance: 1e-6,
        plane_points: None,
        robust: None,
        coplanar_tolerance_px: None,
        noise_px: None,
        held_inliers: None,
        deadline: Deadline::NONE,
    };
    let lines: &'static [LineMatch] = Box::leak(lines.into_boxed_slice());
    let cases = [input(40, &[]), input(20, lines)];
    let mut batches = [Vec::new(), Vec::new()];
    for _ in 0..rounds {
        for (case, out) in cases.iter().zip(&mut batches) {
            let start = Instant::now();
            for _ in 0..20 {
                let plan = features::plan(black_box(case)).expect("a plan");
                black_box(plan.trajectories(&times, None, None).expect("samples"));
            }
            out.push(start.elapsed().as_secs_f64() / 20.0 * 1e6);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (points, mixed) = (median(&mut batches[0]), median(&mut batches[1]));
    println!(
        "median of {rounds} batches: 40 points {points:.1} µs, 20 points + 20 lines {mixed:.1} µs, \
         ratio {:.2} (target ≤ 2)",
        mixed / points
    );
}

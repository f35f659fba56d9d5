//! The cost of lines against points, as a ratio that holds on a shared machine: a planar
//! target of 40 points, and of 20 points + 20 lines (`bench/lines_fixture.rs`), planned
//! and sampled at 101 times; the two cases alternate in batches of 20, and the medians of
//! `rounds` batches are printed with their ratio (target ≤ 2).
//!
//!     cargo run --release --example lines_ratio -- 200

#[path = "../tests/support/scene.rs"]
#[allow(dead_code)]
mod scene;

#[path = "lines_fixture.rs"]
mod lines_fixture;

use std::hint::black_box;
use std::time::Instant;

use servopath::geometry::features;

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let fixture = lines_fixture::Fixture::new();
    let cases = fixture.cases();
    let mut batches = [Vec::new(), Vec::new()];
    for _ in 0..rounds {
        for (case, out) in cases.iter().zip(&mut batches) {
            let start = Instant::now();
            for _ in 0..20 {
                let plan = features::plan(black_box(case)).expect("a plan");
                black_box(
                    plan.trajectories(&fixture.times, None, None)
                        .expect("samples"),
                );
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

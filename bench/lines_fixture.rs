//! The scene both measurements of lines against points plan (criterion's "points and
//! lines" in `benches/core.rs`, and `bench/lines_ratio.rs`): a planar target of 40
//! points, and of 20 points + 20 lines, each line by two of its points in each image
//! (the initial ones elsewhere on the 3-D line). Included with `#[path]` beside
//! `tests/support/scene.rs` as `scene`.

use nalgebra::Vector2;
use servopath::geometry::estimation::lines::LineMatch;
use servopath::geometry::features::FeatureInput;
use servopath::geometry::{Intrinsics, Times};

use crate::scene::{matches, Class, Rng, Scene, V3};

/// The two cases' data, and the 101 times they are sampled at.
pub struct Fixture {
    pub times: Times,
    k: Intrinsics,
    normal: V3,
    initial: Vec<Vector2<f64>>,
    desired: Vec<Vector2<f64>>,
    lines: Vec<LineMatch>,
}

impl Fixture {
    pub fn new() -> Self {
        let scene = Scene::visible(&mut Rng::new(7), Class::General);
        let xs = scene.points(&mut Rng::new(40), 80, 0);
        let (initial, desired) = matches(&scene, &xs);
        let px = |x: &V3, t: f64| Vector2::from(scene.project(x, t));
        let lines = xs[40..]
            .chunks(2)
            .map(|p| {
                let at = |s: f64| p[0] + (p[1] - p[0]) * s;
                let initial = [px(&at(0.2), 0.0), px(&at(0.85), 0.0)];
                LineMatch::new(initial, [px(&p[0], 1.0), px(&p[1], 1.0)], 0).expect("a line")
            })
            .collect();
        Self {
            times: Times::evenly(101).expect("times"),
            k: Intrinsics::new(scene.k, "k").expect("K"),
            normal: scene.normal,
            initial,
            desired,
            lines,
        }
    }

    /// The two cases: 40 points, and 20 points + 20 lines.
    pub fn cases(&self) -> [FeatureInput<'_>; 2] {
        [self.input(40, &[]), self.input(20, &self.lines)]
    }

    fn input<'a>(&'a self, n: usize, lines: &'a [LineMatch]) -> FeatureInput<'a> {
        FeatureInput {
            lines,
            k: Some(&self.k),
            normal_hint: Some(self.normal),
            ..FeatureInput::of_matches(&self.initial[..n], &self.desired[..n])
        }
    }
}

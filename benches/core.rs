//! Criterion benchmarks of the geometry core and of a request's work in process. Scenes come from the same
//! ground-truth generator the tests use.

#[path = "../tests/support/scene.rs"]
#[allow(dead_code)]
mod scene;

#[path = "../bench/lines_fixture.rs"]
mod lines_fixture;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector2;
use scene::{matches, Class, Rng, Scene};
use servopath::api::encode::Syntax;
use servopath::geometry::estimation::epipolar::determined;
use servopath::geometry::estimation::five_point::calibrated_fundamental;
use servopath::geometry::estimation::{estimate_homography, fundamental_linear};
use servopath::geometry::features::{self, FeatureInput};
use servopath::geometry::{
    CollineationPath, Deadline, InitialCollineation, Intrinsics, MotionRequest, SelectionHints,
    Times,
};

fn general_scene() -> Scene {
    Scene::visible(&mut Rng::new(7), Class::General)
}

fn bench_path(c: &mut Criterion) {
    let scene = general_scene();
    let g0 = InitialCollineation::new(scene.collineation_at(0.0) * -2.0).unwrap();
    let k = Intrinsics::new(scene.k, "k").unwrap();
    let hints = SelectionHints {
        normal: Some(scene.normal),
        ..Default::default()
    };
    c.bench_function("split + decomposition (general, with K)", |b| {
        b.iter(|| {
            CollineationPath::plan(
                black_box(&g0),
                MotionRequest::General,
                Some(&k),
                &hints,
                1e-6,
            )
            .unwrap()
        })
    });
    c.bench_function("split + classification (auto, general, with K)", |b| {
        b.iter(|| {
            CollineationPath::plan(black_box(&g0), MotionRequest::Auto, Some(&k), &hints, 1e-6)
                .unwrap()
        })
    });
    let path = CollineationPath::plan(&g0, MotionRequest::General, Some(&k), &hints, 1e-6).unwrap();
    c.bench_function("one sample of G and Ġ", |b| {
        b.iter(|| path.sample(black_box(0.37)))
    });
}

fn points(n: usize, off_plane: usize) -> (Scene, Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let scene = general_scene();
    let xs = scene.points(&mut Rng::new(n as u64), n - off_plane, off_plane);
    let (initial, desired) = matches(&scene, &xs);
    (scene, initial, desired)
}

fn bench_estimation(c: &mut Criterion) {
    let mut group = c.benchmark_group("homography DLT + refinement");
    for n in [8, 100] {
        let (_, initial, desired) = points(n, 0);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| estimate_homography(black_box(&desired), black_box(&initial)).unwrap())
        });
    }
    group.finish();
    let (scene, initial, desired) = points(100, 100);
    c.bench_function("fundamental matrix, 8-point, 100 points", |b| {
        b.iter(|| {
            determined(fundamental_linear(black_box(&desired), black_box(&initial)).unwrap())
                .unwrap()
        })
    });
    // With K: the five-point essential matrices of 56 fives, scored on every match, and
    // the refinement (the 8-point start left out).
    let mut group = c.benchmark_group("calibrated F, five-point");
    let k_inv = scene.k_inv();
    for n in [6, 16, 100] {
        let (d, i) = (&desired[..n], &initial[..n]);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| calibrated_fundamental(black_box(d), black_box(i), &scene.k, &k_inv, None))
        });
    }
    group.finish();
}

fn bench_pipeline(c: &mut Criterion) {
    let mut group = c.benchmark_group("feature pipeline (estimation included)");
    for (n, samples) in [(100, 101), (100, 1010), (1000, 101)] {
        let (scene, initial, desired) = points(n, 0);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let times = Times::evenly(samples).unwrap();
        let input = FeatureInput {
            k: Some(&k),
            normal_hint: Some(scene.normal),
            ..FeatureInput::of_matches(&initial, &desired)
        };
        group.throughput(Throughput::Elements((n * samples) as u64));
        group.bench_with_input(
            BenchmarkId::new(format!("{n} points"), format!("{samples} samples")),
            &(),
            |b, _| {
                b.iter(|| {
                    let plan = features::plan(black_box(&input)).unwrap();
                    plan.trajectories(&times, None, None).unwrap()
                })
            },
        );
    }
    group.finish();
}

/// Lines against points (20 points + 20 lines within 2 × 40 points): a planar target,
/// each line by two of its points in each image, 101 samples, the two cases alternated.
fn bench_lines(c: &mut Criterion) {
    let mut group = c.benchmark_group("points and lines, 101 samples");
    let fixture = lines_fixture::Fixture::new();
    let (cases, times) = (fixture.cases(), &fixture.times);
    let run = |inp: &FeatureInput<'_>| {
        let plan = features::plan(black_box(inp)).unwrap();
        black_box(plan.trajectories(times, None, None).unwrap());
    };
    // Each case timed with the other run between its iterations: both see the same
    // machine at the same moments, so their ratio holds on a shared, noisy host.
    for (i, name) in ["40 points", "20 points + 20 lines"].iter().enumerate() {
        group.bench_function(*name, |b| {
            b.iter_custom(|iters| {
                let mut timed = std::time::Duration::ZERO;
                for _ in 0..iters {
                    let start = std::time::Instant::now();
                    run(&cases[i]);
                    timed += start.elapsed();
                    run(&cases[1 - i]);
                }
                timed
            })
        });
    }
    group.finish();
}

/// Where a load-test request's time goes inside the process, without HTTP: parsing the
/// body, the handler's work (geometry and wire types), and writing the JSON.
fn bench_request(c: &mut Criterion) {
    use servopath::api::answer::Answer;
    use servopath::api::endpoints::collineation_path::{self, types::CollineationPathRequest};
    use servopath::api::endpoints::feature_trajectories::{
        self, types::FeatureTrajectoriesRequest,
    };
    let root = env!("CARGO_MANIFEST_DIR");
    let read = |name: &str| {
        std::fs::read(format!("{root}/bench/requests/{name}.json")).expect("bench request")
    };
    let mut group = c.benchmark_group("load-test request in process");
    let body = read("load_collineation");
    group.bench_function("/collineation-path: parse", |b| {
        b.iter(|| serde_json::from_slice::<CollineationPathRequest>(black_box(&body)).unwrap())
    });
    let req: CollineationPathRequest = serde_json::from_slice(&body).unwrap();
    let bounds = servopath::config::Config::default().limits().bounds();
    let none = Deadline::NONE;
    group.bench_function("/collineation-path: plan and check", |b| {
        b.iter(|| {
            collineation_path::answer(black_box(&req).clone().into(), &bounds, none)
                .map(|_| ())
                .unwrap()
        })
    });
    group.bench_function("/collineation-path: plan, check and write JSON", |b| {
        b.iter(|| {
            let answer =
                collineation_path::answer(black_box(&req).clone().into(), &bounds, none).unwrap();
            answer.data(Syntax::Json, false).unwrap()
        })
    });
    group.bench_function("/collineation-path: plan, check and write CBOR", |b| {
        b.iter(|| {
            let answer =
                collineation_path::answer(black_box(&req).clone().into(), &bounds, none).unwrap();
            answer.data(Syntax::Cbor, false).unwrap()
        })
    });
    let full = collineation_path::answer(req.clone().into(), &bounds, none)
        .unwrap()
        .response()
        .unwrap();
    write_json(&mut group, "/collineation-path: write JSON", &full);
    let body = read("load_features");
    let req: FeatureTrajectoriesRequest = serde_json::from_slice(&body).unwrap();
    group.bench_function("/feature-trajectories: parse", |b| {
        b.iter(|| serde_json::from_slice::<FeatureTrajectoriesRequest>(black_box(&body)).unwrap())
    });
    group.bench_function("/feature-trajectories: estimate and check", |b| {
        b.iter(|| {
            feature_trajectories::answer(black_box(&req).clone().into(), &bounds, none)
                .map(|_| ())
                .unwrap()
        })
    });
    group.bench_function(
        "/feature-trajectories: estimate, check and write JSON",
        |b| {
            b.iter(|| {
                let answer =
                    feature_trajectories::answer(black_box(&req).clone().into(), &bounds, none)
                        .unwrap();
                answer.data(Syntax::Json, false).unwrap()
            })
        },
    );
    let full = feature_trajectories::answer(req.clone().into(), &bounds, none)
        .unwrap()
        .response()
        .unwrap();
    write_json(&mut group, "/feature-trajectories: write JSON", &full);
    group.finish();
}

/// Serializing `resp` into a buffer already as large as the response, so that only the
/// writer is timed.
fn write_json<T: serde::Serialize>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    resp: &T,
) {
    let mut out = Vec::with_capacity(serde_json::to_vec(resp).unwrap().len());
    group.bench_function(name, |b| {
        b.iter(|| {
            out.clear();
            serde_json::to_writer(&mut out, black_box(resp)).unwrap();
            out.len()
        })
    });
}

/// Writing a 100-point × 1,000-sample /feature-trajectories answer (about 8 MB of JSON)
/// as JSON and as CBOR: the serializer alone, into a buffer already large enough.
fn bench_answer_encoding(c: &mut Criterion) {
    use servopath::api::encode::{write_cbor, write_json};
    use servopath::api::endpoints::feature_trajectories::{
        self, types::FeatureTrajectoriesRequest,
    };
    let (scene, initial, desired) = points(100, 0);
    let pairs: Vec<serde_json::Value> = initial
        .iter()
        .zip(&desired)
        .map(|(a, b)| serde_json::json!({"initial": [a.x, a.y], "desired": [b.x, b.y]}))
        .collect();
    let k = scene.k;
    let body = serde_json::json!({
        "points": pairs,
        "k": [[k.m11, k.m12, k.m13], [k.m21, k.m22, k.m23], [k.m31, k.m32, k.m33]],
        "normal_hint": [scene.normal.x, scene.normal.y, scene.normal.z],
        "samples": 1000,
    });
    let req: FeatureTrajectoriesRequest = serde_json::from_value(body).unwrap();
    let bounds = servopath::config::Config::default().limits().bounds();
    let answer = feature_trajectories::answer(req.into(), &bounds, Deadline::NONE)
        .unwrap()
        .response()
        .unwrap();
    let mut group = c.benchmark_group("write a 100 × 1000 feature answer");
    let mut out = Vec::new();
    write_json(&mut out, &answer);
    let capacity = out.len();
    group.throughput(Throughput::Bytes(capacity as u64));
    group.bench_function("JSON", |b| {
        let mut out = Vec::with_capacity(capacity);
        b.iter(|| {
            out.clear();
            write_json(&mut out, black_box(&answer));
            out.len()
        })
    });
    group.bench_function("CBOR", |b| {
        let mut out = Vec::with_capacity(capacity);
        b.iter(|| {
            out.clear();
            write_cbor(&mut out, black_box(&answer));
            out.len()
        })
    });
    group.finish();
}

/// Keeping the target in view, 12 points: the certified check of an optimal path that
/// stays in view (all `keep_in_view` does then), and the constrained planning of one that
/// leaves it.
fn bench_in_view(c: &mut Criterion) {
    let margin = 10.0;
    let plan_of = |scene: &Scene, xs: &[scene::V3]| {
        let (initial, desired) = matches(scene, xs);
        let k = Intrinsics::new(scene.k, "k").unwrap();
        let plan = features::plan(&FeatureInput {
            k: Some(&k),
            motion: MotionRequest::General,
            normal_hint: Some(scene.normal),
            ..FeatureInput::of_matches(&initial, &desired)
        })
        .unwrap();
        (plan, k, [scene.width, scene.height])
    };
    let mut group = c.benchmark_group("keep in view, 12 points");
    // The first seeded scene whose 12 points stay in view on the optimal path.
    let (plan, k, size) = (0..)
        .map(|seed| {
            let mut rng = Rng::new(seed);
            let scene = Scene::visible(&mut rng, Class::General);
            let xs = scene.points(&mut rng, 12, 0);
            plan_of(&scene, &xs)
        })
        .find(|(plan, k, size)| {
            plan.clone()
                .keep_in_view(k, *size, 1.0, Deadline::NONE)
                .is_ok_and(|f| !f.active)
        })
        .unwrap();
    group.bench_function("certified check of a path in view", |b| {
        b.iter(|| {
            let mut p = plan.clone();
            p.keep_in_view(&k, size, black_box(1.0), Deadline::NONE)
                .unwrap()
        })
    });
    let (scene, xs) = scene::leaving_view(&mut Rng::new(22), margin, 12, true);
    let (plan, k, size) = plan_of(&scene, &xs);
    assert!(
        plan.clone()
            .keep_in_view(&k, size, margin, Deadline::NONE)
            .unwrap()
            .active
    );
    group.bench_function("constrained planning", |b| {
        b.iter(|| {
            let mut p = plan.clone();
            p.keep_in_view(&k, size, black_box(margin), Deadline::NONE)
                .unwrap()
        })
    });
    group.finish();
}

criterion_group!(
    benches,
    bench_in_view,
    bench_answer_encoding,
    bench_path,
    bench_estimation,
    bench_pipeline,
    bench_lines,
    bench_request
);
criterion_main!(benches);

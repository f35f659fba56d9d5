//! JSON shapes of the wire format, for the HTTP tests.

use serde_json::{json, Value};

use super::scene::{matches, Scene, M3, V3};

/// A matrix as `[[…],[…],[…]]`, row-major.
pub fn mat_json(m: &M3) -> Value {
    json!([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
    ])
}

/// Matched points `[{"initial": [x, y], "desired": [x, y]}, …]` of a scene's 3-D points.
pub fn points_json(scene: &Scene, xs: &[V3]) -> Vec<Value> {
    let (initial, desired) = matches(scene, xs);
    initial
        .iter()
        .zip(&desired)
        .map(|(a, b)| json!({"initial": [a.x, a.y], "desired": [b.x, b.y]}))
        .collect()
}

/// A `[[…],[…],[…]]` of the response back into a matrix.
pub fn json_mat(v: &Value) -> M3 {
    M3::from_fn(|i, j| v[i][j].as_f64().expect("a number"))
}

/// A `[x, y, z]` of the response back into a vector.
pub fn json_vec(v: &Value) -> V3 {
    V3::from_fn(|i, _| v[i].as_f64().expect("a number"))
}

/// Matched lines `[{"initial": [[x, y], [x, y]], "desired": [[x, y], [x, y]]}, …]` of 3-D
/// segments (a, b): the desired image's points at a and b, the initial image's elsewhere
/// on the 3-D line (at 0.2 and 0.85 of the way), so that no point corresponds.
pub fn lines_json(scene: &Scene, segments: &[(V3, V3)]) -> Vec<Value> {
    segments
        .iter()
        .map(|(a, b)| {
            let at = |s: f64, t: f64| scene.project(&(a + (b - a) * s), t);
            json!({
                "initial": [at(0.2, 0.0), at(0.85, 0.0)],
                "desired": [at(0.0, 1.0), at(1.0, 1.0)],
            })
        })
        .collect()
}

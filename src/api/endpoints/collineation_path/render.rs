//! The pictures and tables of /collineation-path: the camera trajectory in F* (the
//! paper's Figure 2) as SVG, and the samples as CSV.

use std::fmt::Write as _;

use svg::node::element::{Group, Line, Polyline, Rectangle, Text, Title};
use svg::Document;

use super::types::{CollineationPathResponse, PathSampleWire};
use crate::api::encode::unsigned_zero;
use crate::api::picture::*;
use crate::api::wire::CameraWire;
use crate::geometry::linalg::Vec3;
use crate::geometry::path::rotation::exp_so3;

/// The header of the path's table: t, [time_s], q, the nine entries of G and of Ġ, and
/// the camera pose when there is one.
pub fn path_csv_header(timed: bool, camera: bool) -> String {
    let mut out = String::with_capacity(512);
    out.push('t');
    if timed {
        out.push_str(",time_s");
    }
    out.push_str(",q");
    for name in ["g", "g_dot"] {
        for i in 0..3 {
            for j in 0..3 {
                let _ = write!(out, ",{name}{i}{j}");
            }
        }
    }
    if camera {
        for v in ["rotation", "translation", "centre"] {
            for c in ["x", "y", "z"] {
                let _ = write!(out, ",{v}_{c}");
            }
        }
    }
    out.push('\n');
    out
}

/// One row of the path's table ([`path_csv_header`]).
pub fn path_csv_row(out: &mut String, s: &PathSampleWire, camera: Option<&CameraWire>) {
    let _ = write!(out, "{}", s.t);
    if let Some(ts) = s.time_s {
        let _ = write!(out, ",{ts}");
    }
    let _ = write!(out, ",{}", s.q);
    for m in [&s.g, &s.g_dot] {
        for row in &m.0 {
            for v in row {
                let _ = write!(out, ",{}", unsigned_zero(*v));
            }
        }
    }
    if let Some(c) = camera {
        for v in [&c.rotation, &c.translation, &c.centre] {
            for x in &v.0 {
                let _ = write!(out, ",{}", unsigned_zero(*x));
            }
        }
    }
    out.push('\n');
}

/// One row per sample ([`path_csv_header`], [`path_csv_row`]).
pub fn path_csv(body: &CollineationPathResponse) -> String {
    let timed = body.samples.first().is_some_and(|s| s.time_s.is_some());
    let mut out = path_csv_header(timed, body.camera.is_some());
    out.reserve(body.samples.len() * 400);
    for (k, s) in body.samples.iter().enumerate() {
        path_csv_row(&mut out, s, body.camera.as_ref().and_then(|c| c.get(k)));
    }
    out
}

/// The camera trajectory in F* (Figure 2), in three orthographic views (X–Z from above,
/// X–Y from the front, Z–Y from the side), units of d*: the path of the camera centre
/// and the optical axis Rᵀ(t) e3 drawn at every sample.
pub fn camera_svg(body: &CollineationPathResponse) -> String {
    let cams = body.camera.as_deref().unwrap_or(&[]);
    let centres: Vec<Vec3> = cams.iter().map(|c| Vec3::from(c.centre.0)).collect();
    let axes: Vec<Vec3> = cams
        .iter()
        .map(|c| exp_so3(&Vec3::from(c.rotation.0)).transpose() * Vec3::z())
        .collect();
    let span = centres
        .iter()
        .flat_map(|c| c.iter().copied())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(0.05);
    let (width, height) = (1000.0, 480.0);
    let mut doc = Document::new()
        .set("viewBox", (0, 0, width, height))
        .set("width", width)
        .set("height", height)
        .add(Title::new(
            "servopath: planned camera trajectory in F* (units of d*)",
        ))
        .add(
            Rectangle::new()
                .set("width", width)
                .set("height", height)
                .set("fill", "white"),
        );
    let views: [View; 3] = [
        ("top (X–Z)", 0, 2, "X (d*)", "Z (d*)"),
        ("front (X–Y)", 0, 1, "X (d*)", "Y (d*)"),
        ("side (Z–Y)", 2, 1, "Z (d*)", "Y (d*)"),
    ];
    for (v, view) in views.iter().enumerate() {
        doc = doc.add(camera_view(v, view, &centres, &axes, 0.15 * span));
    }
    let [a, b, c, d] = camera_legend();
    doc.add(legend(80.0, 440.0, &[a, b]))
        .add(legend(480.0, 440.0, &[c, d]))
        .to_string()
}

/// A view of the camera path: its name, the two axes of F* it shows, their labels.
type View = (&'static str, usize, usize, &'static str, &'static str);

/// One view of the camera centres and optical axes (arrows of length `arrow`), the
/// `v`-th panel from the left.
fn camera_view(v: usize, view: &View, centres: &[Vec3], axes: &[Vec3], arrow: f64) -> Group {
    let &(name, a, b, xl, yl) = view;
    let pts = centres
        .iter()
        .zip(axes)
        .flat_map(|(c, d)| [[c[a], c[b]], [c[a] + arrow * d[a], c[b] + arrow * d[b]]]);
    let bb = bounds(pts.chain([[0.0, 0.0]]));
    // Y of F* points down in the image convention; draw Y down, X and Z up/right.
    let panel = Panel::new(70.0 + 320.0 * v as f64, 75.0, 250.0, 300.0, bb, b == 1);
    let mut g = Group::new()
        .set("class", "view")
        .set("data-view", name)
        .add(panel.axes(xl, yl))
        .add(
            Text::new(name)
                .set("x", panel.x0 + 5.0)
                .set("y", 18.0)
                .set("font-family", "sans-serif")
                .set("font-size", 13),
        );
    for (c, d) in centres.iter().zip(axes) {
        let (x0, y0) = panel.map(c[a], c[b]);
        let (x1, y1) = panel.map(c[a] + arrow * d[a], c[b] + arrow * d[b]);
        g = g.add(
            Line::new()
                .set("class", "optical-axis")
                .set("x1", x0)
                .set("y1", y0)
                .set("x2", x1)
                .set("y2", y1)
                .set("stroke", "#2ca02c"),
        );
    }
    g = g.add(
        Polyline::new()
            .set("class", "camera-path")
            .set(
                "points",
                points_attr(centres.iter().map(|c| panel.map(c[a], c[b]))),
            )
            .set("fill", "none")
            .set("stroke", "#1f77b4")
            .set("stroke-width", 2),
    );
    if let (Some(first), Some(last)) = (centres.first(), centres.last()) {
        let (x, y) = panel.map(first[a], first[b]);
        g = g.add(initial_mark(x, y, 5.0, "#d62728").set("class", "initial"));
        let (x, y) = panel.map(last[a], last[b]);
        g = g.add(desired_mark(x, y, 5.0, "#333").set("class", "desired"));
    }
    g
}

/// The legend's four entries.
fn camera_legend() -> [(&'static str, Group); 4] {
    [
        (
            "initial camera",
            Group::new().add(initial_mark(0.0, 0.0, 5.0, "#d62728")),
        ),
        (
            "desired camera (origin of F*)",
            Group::new().add(desired_mark(0.0, 0.0, 5.0, "#333")),
        ),
        ("camera centre path", line_mark("#1f77b4", 2.0, None)),
        (
            "optical axis at each sample",
            line_mark("#2ca02c", 1.0, None),
        ),
    ]
}

//! Pictures and tables of a plan: the image trajectories of the points (the
//! paper's Figure 3) and the camera trajectory in F* (Figure 2) as SVG, and both as CSV.

use std::fmt::Write as _;

use svg::node::element::{Circle, Group, Line, Path, Polyline, Rectangle, Text, Title};
use svg::Document;

use super::negotiate::unsigned_zero;
use super::types::{
    CameraWire, CollineationPathResponse, FeatureTrajectoriesResponse, PathSampleWire, SampleView,
};
use crate::geometry::path::rotation::exp_so3;
use crate::geometry::Vec3;

/// The most point-samples (samples × points; samples of a camera path) a picture draws:
/// more than a screen shows, and a picture is held whole while it is written.
pub const MAX_PICTURE_POINT_SAMPLES: usize = 100_000;

const COLOURS: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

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

/// The header of the features' table: t, [time_s], point, x, y, vx, vy, beta, inlier.
pub fn features_csv_header(timed: bool) -> String {
    if timed {
        "t,time_s,point,x,y,vx,vy,beta,inlier\n".into()
    } else {
        "t,point,x,y,vx,vy,beta,inlier\n".into()
    }
}

/// The rows of one sample of the features' table, a row per point.
pub fn features_csv_rows(
    out: &mut String,
    sample: &SampleView<'_>,
    beta: &[f64],
    inliers: &[bool],
) {
    let rows = sample.points.iter().zip(sample.velocities).enumerate();
    for (i, (p, v)) in rows {
        let [x, y] = p.map(unsigned_zero);
        let [vx, vy] = v.map(unsigned_zero);
        let _ = write!(out, "{}", sample.t);
        if let Some(ts) = sample.time_s {
            let _ = write!(out, ",{ts}");
        }
        let _ = writeln!(
            out,
            ",{i},{x},{y},{vx},{vy},{},{}",
            unsigned_zero(beta[i]),
            inliers[i]
        );
    }
}

/// One row per sample and point ([`features_csv_header`], [`features_csv_rows`]).
pub fn features_csv(body: &FeatureTrajectoriesResponse) -> String {
    let s = &body.samples;
    let mut out = features_csv_header(s.duration_s.is_some());
    out.reserve(s.points.len() * 96);
    for k in 0..s.times.len() {
        features_csv_rows(&mut out, &s.view(k), &body.beta, &body.inliers);
    }
    out
}

/// A "nice" tick step for a span.
fn tick_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(f64::MIN_POSITIVE);
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn fmt_tick(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Bounds of a set of 2-D points, padded, never empty.
fn bounds(points: impl Iterator<Item = [f64; 2]>) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for [x, y] in points {
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    if !b.iter().all(|v| v.is_finite()) {
        return [0.0, 0.0, 1.0, 1.0];
    }
    let pad = 0.05 * (b[2] - b[0]).max(b[3] - b[1]).max(1e-9);
    [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad]
}

/// A panel mapping data coordinates to canvas coordinates (y down when `y_down`).
struct Panel {
    x0: f64,
    y0: f64,
    h: f64,
    b: [f64; 4],
    scale: f64,
    y_down: bool,
}

impl Panel {
    fn new(x0: f64, y0: f64, w: f64, h: f64, b: [f64; 4], y_down: bool) -> Self {
        let scale = (w / (b[2] - b[0])).min(h / (b[3] - b[1]));
        Self {
            x0,
            y0,
            h,
            b,
            scale,
            y_down,
        }
    }

    fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let cx = self.x0 + (x - self.b[0]) * self.scale;
        let cy = if self.y_down {
            self.y0 + (y - self.b[1]) * self.scale
        } else {
            self.y0 + self.h - (y - self.b[1]) * self.scale
        };
        (cx, cy)
    }

    /// Frame, ticks and labels of the panel's axes.
    fn axes(&self, x_label: &str, y_label: &str) -> Group {
        let mut g = Group::new()
            .set("class", "axes")
            .set("font-family", "sans-serif")
            .set("font-size", 11);
        let used_w = (self.b[2] - self.b[0]) * self.scale;
        let used_h = (self.b[3] - self.b[1]) * self.scale;
        let top = if self.y_down {
            self.y0
        } else {
            self.y0 + self.h - used_h
        };
        g = g.add(
            Rectangle::new()
                .set("x", self.x0)
                .set("y", top)
                .set("width", used_w)
                .set("height", used_h)
                .set("fill", "none")
                .set("stroke", "#444"),
        );
        let step = tick_step(self.b[2] - self.b[0], 6.0);
        let mut v = (self.b[0] / step).ceil() * step;
        while v <= self.b[2] {
            let (cx, _) = self.map(v, self.b[1]);
            let ty = if self.y_down { top } else { top + used_h };
            let dir = if self.y_down { -5.0 } else { 5.0 };
            g = g.add(
                Line::new()
                    .set("x1", cx)
                    .set("y1", ty)
                    .set("x2", cx)
                    .set("y2", ty + dir)
                    .set("stroke", "#444"),
            );
            g = g.add(
                Text::new(fmt_tick(v))
                    .set("x", cx)
                    .set("y", ty + 3.0 * dir)
                    .set("text-anchor", "middle"),
            );
            v += step;
        }
        let step = tick_step(self.b[3] - self.b[1], 6.0);
        let mut v = (self.b[1] / step).ceil() * step;
        while v <= self.b[3] {
            let (_, cy) = self.map(self.b[0], v);
            g = g.add(
                Line::new()
                    .set("x1", self.x0)
                    .set("y1", cy)
                    .set("x2", self.x0 - 5.0)
                    .set("y2", cy)
                    .set("stroke", "#444"),
            );
            g = g.add(
                Text::new(fmt_tick(v))
                    .set("x", self.x0 - 8.0)
                    .set("y", cy + 4.0)
                    .set("text-anchor", "end"),
            );
            v += step;
        }
        let label_y = if self.y_down {
            top - 28.0
        } else {
            top + used_h + 32.0
        };
        g = g.add(
            Text::new(x_label)
                .set("x", self.x0 + used_w / 2.0)
                .set("y", label_y)
                .set("text-anchor", "middle"),
        );
        g.add(
            Text::new(y_label)
                .set("x", self.x0 - 48.0)
                .set("y", top + used_h / 2.0)
                .set("text-anchor", "middle")
                .set(
                    "transform",
                    format!("rotate(-90 {} {})", self.x0 - 48.0, top + used_h / 2.0),
                ),
        )
    }
}

fn points_attr(pts: impl Iterator<Item = (f64, f64)>) -> String {
    let mut s = String::new();
    for (x, y) in pts {
        let _ = write!(s, "{x:.2},{y:.2} ");
    }
    s.trim_end().to_string()
}

/// The dot that marks where a point (or the camera) starts.
fn initial_mark(cx: f64, cy: f64, r: f64, fill: &str) -> Circle {
    Circle::new()
        .set("cx", cx)
        .set("cy", cy)
        .set("r", r)
        .set("fill", fill)
}

/// The open square that marks where a point (or the camera) must arrive.
fn desired_mark(cx: f64, cy: f64, half: f64, stroke: &str) -> Rectangle {
    Rectangle::new()
        .set("x", cx - half)
        .set("y", cy - half)
        .set("width", 2.0 * half)
        .set("height", 2.0 * half)
        .set("fill", "none")
        .set("stroke", stroke)
        .set("stroke-width", 2)
}

/// A short horizontal stroke for a legend entry.
fn line_mark(stroke: &str, width: f64, dash: Option<&str>) -> Group {
    let mut line = Line::new()
        .set("x1", -8)
        .set("x2", 8)
        .set("y1", 0)
        .set("y2", 0)
        .set("stroke", stroke)
        .set("stroke-width", width);
    if let Some(d) = dash {
        line = line.set("stroke-dasharray", d);
    }
    Group::new().add(line)
}

fn legend(x: f64, y: f64, items: &[(&str, Group)]) -> Group {
    let mut g = Group::new()
        .set("class", "legend")
        .set("font-family", "sans-serif")
        .set("font-size", 12);
    for (i, (label, mark)) in items.iter().enumerate() {
        let yy = y + 18.0 * i as f64;
        g = g.add(
            mark.clone()
                .set("transform", format!("translate({x} {yy})")),
        );
        g = g.add(Text::new(*label).set("x", x + 16.0).set("y", yy + 4.0));
    }
    g
}

/// The image plane (Figure 3): one polyline per point, initial points as circles,
/// desired points as squares, the image border and the stretches outside it.
/// What the picture of a `keep_in_view` answer adds: the margin as an inner border and,
/// when the constrained path is active, the optimal path's samples (drawn faintly, dashed).
#[derive(Debug, Clone, Default)]
pub struct InViewOverlay {
    pub margin_px: Option<f64>,
    /// Row-major like the answer's samples.
    pub optimal: Option<Vec<[f64; 2]>>,
}

pub fn trajectories_svg(
    body: &FeatureTrajectoriesResponse,
    image_size: Option<[f64; 2]>,
    overlay: &InViewOverlay,
) -> String {
    let s = &body.samples;
    let n = s.point_count;
    let samples = s.times.len();
    let mut extent: Vec<[f64; 2]> = s.points.clone();
    if let Some([w, h]) = image_size {
        extent.extend([[0.0, 0.0], [w, h]]);
    }
    let b = bounds(extent.into_iter());
    let (width, height) = (900.0, 700.0);
    let panel = Panel::new(70.0, 60.0, 640.0, 600.0, b, true);
    let mut doc = Document::new()
        .set("viewBox", (0, 0, width, height))
        .set("width", width)
        .set("height", height)
        .add(Title::new("servopath: planned image trajectories s*(t)"))
        .add(
            Rectangle::new()
                .set("width", width)
                .set("height", height)
                .set("fill", "white"),
        )
        .add(panel.axes("x (px)", "y (px, down)"));
    if let Some([w, h]) = image_size {
        let (x0, y0) = panel.map(0.0, 0.0);
        let (x1, y1) = panel.map(w, h);
        doc = doc.add(
            Rectangle::new()
                .set("class", "image-border")
                .set("x", x0)
                .set("y", y0)
                .set("width", x1 - x0)
                .set("height", y1 - y0)
                .set("fill", "none")
                .set("stroke", "black")
                .set("stroke-width", 2)
                .set("stroke-dasharray", "6 3"),
        );
        if let Some(m) = overlay.margin_px {
            let (x0, y0) = panel.map(m, m);
            let (x1, y1) = panel.map(w - m, h - m);
            doc = doc.add(
                Rectangle::new()
                    .set("class", "margin-border")
                    .set("x", x0.min(x1))
                    .set("y", y0.min(y1))
                    .set("width", (x1 - x0).abs())
                    .set("height", (y1 - y0).abs())
                    .set("fill", "none")
                    .set("stroke", "#888")
                    .set("stroke-width", 1)
                    .set("stroke-dasharray", "2 2"),
            );
        }
    }
    for i in 0..n {
        let colour = COLOURS[i % COLOURS.len()];
        if let Some(optimal) = &overlay.optimal {
            let pts = (0..samples)
                .map(|k| optimal[k * n + i])
                .map(|[x, y]| panel.map(x, y));
            doc = doc.add(
                Polyline::new()
                    .set("class", "optimal")
                    .set("data-point", i)
                    .set("points", points_attr(pts))
                    .set("fill", "none")
                    .set("stroke", colour)
                    .set("stroke-width", 1)
                    .set("stroke-opacity", 0.4)
                    .set("stroke-dasharray", "4 3"),
            );
        }
        let pts = (0..samples)
            .map(|k| s.points[k * n + i])
            .map(|[x, y]| panel.map(x, y));
        doc = doc.add(
            Polyline::new()
                .set("class", "trajectory")
                .set("data-point", i)
                .set("points", points_attr(pts))
                .set("fill", "none")
                .set("stroke", colour)
                .set("stroke-width", 1.5),
        );
        if let Some([w, h]) = image_size {
            let outside = |k: usize| {
                let [x, y] = s.points[k * n + i];
                x < 0.0 || y < 0.0 || x > w || y > h
            };
            let mut d = String::new();
            for k in 0..samples {
                if outside(k) {
                    let (x, y) = panel.map(s.points[k * n + i][0], s.points[k * n + i][1]);
                    let start = k == 0 || !outside(k - 1);
                    let _ = write!(d, "{}{x:.2},{y:.2} ", if start { "M" } else { "L" });
                }
            }
            if !d.is_empty() {
                doc = doc.add(
                    Path::new()
                        .set("class", "outside")
                        .set("d", d.trim_end())
                        .set("fill", "none")
                        .set("stroke", "red")
                        .set("stroke-width", 4)
                        .set("stroke-opacity", 0.6),
                );
            }
        }
        if samples > 0 {
            let [x, y] = s.points[i];
            let (cx, cy) = panel.map(x, y);
            doc = doc.add(initial_mark(cx, cy, 4.0, colour).set("class", "initial"));
            let [x, y] = s.points[(samples - 1) * n + i];
            let (cx, cy) = panel.map(x, y);
            doc = doc.add(desired_mark(cx, cy, 4.0, colour).set("class", "desired"));
        }
    }
    let mark_initial = Group::new().add(initial_mark(0.0, 0.0, 4.0, "#333"));
    let mark_desired = Group::new().add(desired_mark(0.0, 0.0, 4.0, "#333"));
    let mark_path = line_mark("#333", 1.5, None);
    let mut items = vec![
        ("initial point", mark_initial),
        ("desired point", mark_desired),
        ("trajectory s*(t)", mark_path),
    ];
    if image_size.is_some() {
        items.push(("image border", line_mark("black", 2.0, Some("6 3"))));
        items.push((
            "outside the image",
            line_mark("red", 4.0, None).set("opacity", 0.6),
        ));
        if overlay.margin_px.is_some() {
            items.push(("margin", line_mark("#888", 1.0, Some("2 2"))));
        }
    }
    if overlay.optimal.is_some() {
        items.push((
            "optimal path (not in view)",
            line_mark("#333", 1.0, Some("4 3")).set("opacity", 0.4),
        ));
    }
    let info_y = 200.0 + 18.0 * (items.len() as f64 - 5.0).max(0.0);
    doc = doc.add(legend(735.0, 80.0, &items));
    let info = [
        format!("{n} points, {samples} samples"),
        format!("motion: {:?}", body.motion).to_lowercase(),
    ];
    for (j, line) in info.iter().enumerate() {
        doc = doc.add(
            Text::new(line.as_str())
                .set("x", 735.0)
                .set("y", info_y + 16.0 * j as f64)
                .set("font-family", "sans-serif")
                .set("font-size", 11),
        );
    }
    doc.to_string()
}

/// The camera trajectory in F* (Figure 2), in three orthographic views (X–Z from above,
/// X–Y from the front, Z–Y from the side), units of d*: the path of the camera centre
/// and the optical axis Rᵀ(t) e3 drawn at every sample.
pub fn camera_svg(body: &CollineationPathResponse) -> String {
    let cams = body.camera.as_deref().unwrap_or(&[]);
    let centres: Vec<Vec3> = cams
        .iter()
        .map(|c| Vec3::new(c.centre.0[0], c.centre.0[1], c.centre.0[2]))
        .collect();
    let axes: Vec<Vec3> = cams
        .iter()
        .map(|c| {
            exp_so3(&Vec3::new(
                c.rotation.0[0],
                c.rotation.0[1],
                c.rotation.0[2],
            ))
            .transpose()
                * Vec3::z()
        })
        .collect();
    let span = centres
        .iter()
        .flat_map(|c| c.iter().copied())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(0.05);
    let arrow = 0.15 * span;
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
    let views: [(&str, usize, usize, &str, &str); 3] = [
        ("top (X–Z)", 0, 2, "X (d*)", "Z (d*)"),
        ("front (X–Y)", 0, 1, "X (d*)", "Y (d*)"),
        ("side (Z–Y)", 2, 1, "Z (d*)", "Y (d*)"),
    ];
    for (v, (name, a, b, xl, yl)) in views.iter().enumerate() {
        let pts = centres.iter().zip(&axes).flat_map(|(c, d)| {
            [
                [c[*a], c[*b]],
                [c[*a] + arrow * d[*a], c[*b] + arrow * d[*b]],
            ]
        });
        let bb = bounds(pts.chain([[0.0, 0.0]]));
        // Y of F* points down in the image convention; draw Y down, X and Z up/right.
        let y_down = *b == 1;
        let panel = Panel::new(70.0 + 320.0 * v as f64, 75.0, 250.0, 300.0, bb, y_down);
        let mut g = Group::new().set("class", "view").set("data-view", *name);
        g = g.add(panel.axes(xl, yl));
        g = g.add(
            Text::new(*name)
                .set("x", panel.x0 + 5.0)
                .set("y", 18.0)
                .set("font-family", "sans-serif")
                .set("font-size", 13),
        );
        for (c, d) in centres.iter().zip(&axes) {
            let (x0, y0) = panel.map(c[*a], c[*b]);
            let (x1, y1) = panel.map(c[*a] + arrow * d[*a], c[*b] + arrow * d[*b]);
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
                    points_attr(centres.iter().map(|c| panel.map(c[*a], c[*b]))),
                )
                .set("fill", "none")
                .set("stroke", "#1f77b4")
                .set("stroke-width", 2),
        );
        if let (Some(first), Some(last)) = (centres.first(), centres.last()) {
            let (x, y) = panel.map(first[*a], first[*b]);
            g = g.add(initial_mark(x, y, 5.0, "#d62728").set("class", "initial"));
            let (x, y) = panel.map(last[*a], last[*b]);
            g = g.add(desired_mark(x, y, 5.0, "#333").set("class", "desired"));
        }
        doc = doc.add(g);
    }
    let items = [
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
    ];
    doc.add(legend(80.0, 440.0, &items[..2]))
        .add(legend(480.0, 440.0, &items[2..]))
        .to_string()
}

//! The pictures and tables of /feature-trajectories: the image trajectories of the
//! points (the paper's Figure 3) as SVG, and the samples as CSV.

use std::fmt::Write as _;

use svg::node::element::{Group, Path, Polyline, Rectangle, Text, Title};
use svg::Document;

use super::types::{FeatureSamples, FeatureTrajectoriesResponse, SampleView};
use crate::api::encode::unsigned_zero;
use crate::api::picture::*;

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
    let (n, samples) = (s.point_count, s.times.len());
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
    if let Some(size) = image_size {
        doc = image_borders(doc, &panel, size, overlay.margin_px);
    }
    for i in 0..n {
        doc = point_paths(doc, &panel, s, i, image_size, overlay.optimal.as_deref());
    }
    let items = trajectory_legend(image_size, overlay);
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

/// The image's border, and the margin's inside it when `keep_in_view` asked for one.
fn image_borders(doc: Document, panel: &Panel, [w, h]: [f64; 2], margin: Option<f64>) -> Document {
    let (x0, y0) = panel.map(0.0, 0.0);
    let (x1, y1) = panel.map(w, h);
    let doc = doc.add(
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
    let Some(m) = margin else {
        return doc;
    };
    let (x0, y0) = panel.map(m, m);
    let (x1, y1) = panel.map(w - m, h - m);
    doc.add(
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
    )
}

/// Point `i`'s trajectory (under it the optimal path it leaves, when constrained), its
/// stretches outside the image, and its start and goal.
fn point_paths(
    mut doc: Document,
    panel: &Panel,
    s: &FeatureSamples,
    i: usize,
    image_size: Option<[f64; 2]>,
    optimal: Option<&[[f64; 2]]>,
) -> Document {
    let (n, samples) = (s.point_count, s.times.len());
    let colour = COLOURS[i % COLOURS.len()];
    let at = |points: &[[f64; 2]], k: usize| {
        let [x, y] = points[k * n + i];
        panel.map(x, y)
    };
    if let Some(optimal) = optimal {
        doc = doc.add(
            Polyline::new()
                .set("class", "optimal")
                .set("data-point", i)
                .set("points", points_attr((0..samples).map(|k| at(optimal, k))))
                .set("fill", "none")
                .set("stroke", colour)
                .set("stroke-width", 1)
                .set("stroke-opacity", 0.4)
                .set("stroke-dasharray", "4 3"),
        );
    }
    doc = doc.add(
        Polyline::new()
            .set("class", "trajectory")
            .set("data-point", i)
            .set(
                "points",
                points_attr((0..samples).map(|k| at(&s.points, k))),
            )
            .set("fill", "none")
            .set("stroke", colour)
            .set("stroke-width", 1.5),
    );
    if let Some(outside) = image_size.and_then(|size| outside_path(panel, s, i, size)) {
        doc = doc.add(outside);
    }
    if samples > 0 {
        let (cx, cy) = at(&s.points, 0);
        doc = doc.add(initial_mark(cx, cy, 4.0, colour).set("class", "initial"));
        let (cx, cy) = at(&s.points, samples - 1);
        doc = doc.add(desired_mark(cx, cy, 4.0, colour).set("class", "desired"));
    }
    doc
}

/// The stretches of point `i`'s trajectory outside an image of `[w, h]`, if any.
fn outside_path(panel: &Panel, s: &FeatureSamples, i: usize, [w, h]: [f64; 2]) -> Option<Path> {
    let n = s.point_count;
    let outside = |k: usize| {
        let [x, y] = s.points[k * n + i];
        x < 0.0 || y < 0.0 || x > w || y > h
    };
    let mut d = String::new();
    for k in 0..s.times.len() {
        if outside(k) {
            let (x, y) = panel.map(s.points[k * n + i][0], s.points[k * n + i][1]);
            let start = k == 0 || !outside(k - 1);
            let _ = write!(d, "{}{x:.2},{y:.2} ", if start { "M" } else { "L" });
        }
    }
    (!d.is_empty()).then(|| {
        Path::new()
            .set("class", "outside")
            .set("d", d.trim_end())
            .set("fill", "none")
            .set("stroke", "red")
            .set("stroke-width", 4)
            .set("stroke-opacity", 0.6)
    })
}

/// The legend's entries: the marks, and what the image size and `keep_in_view` add.
fn trajectory_legend(
    image_size: Option<[f64; 2]>,
    overlay: &InViewOverlay,
) -> Vec<(&'static str, Group)> {
    let mut items = vec![
        (
            "initial point",
            Group::new().add(initial_mark(0.0, 0.0, 4.0, "#333")),
        ),
        (
            "desired point",
            Group::new().add(desired_mark(0.0, 0.0, 4.0, "#333")),
        ),
        ("trajectory s*(t)", line_mark("#333", 1.5, None)),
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
    items
}

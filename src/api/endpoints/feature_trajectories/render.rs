//! The pictures and tables of /feature-trajectories: the image trajectories of the
//! points (the paper's Figure 3) as SVG, and the samples as CSV.

use std::fmt::Write as _;

use svg::node::element::{Group, Path, Polyline, Rectangle, Text, Title};
use svg::Document;

use super::types::{FeatureSamples, FeatureTrajectoriesResponse, SampleView};
use crate::api::encode::unsigned_zero;
use crate::api::picture::*;

/// The header of the features' table: t, [time_s], point, x, y, vx, vy, beta, inlier,
/// and with lines: line, rho, theta, rho_dot, theta_dot (a row per point, then per line,
/// each leaving the other's columns empty).
pub fn features_csv_header(timed: bool, lines: bool) -> String {
    let mut h = String::from(if timed {
        "t,time_s,point,x,y,vx,vy,beta,inlier"
    } else {
        "t,point,x,y,vx,vy,beta,inlier"
    });
    if lines {
        h.push_str(",line,rho,theta,rho_dot,theta_dot");
    }
    h.push('\n');
    h
}

/// The rows of one sample of the features' table, a row per point.
pub fn features_csv_rows(
    out: &mut String,
    sample: &SampleView<'_>,
    beta: &[f64],
    inliers: &[bool],
    line_inliers: &[bool],
) {
    let with_lines = !line_inliers.is_empty();
    let start = |out: &mut String| {
        let _ = write!(out, "{}", sample.t);
        if let Some(ts) = sample.time_s {
            let _ = write!(out, ",{ts}");
        }
    };
    let rows = sample.points.iter().zip(sample.velocities).enumerate();
    for (i, (p, v)) in rows {
        let [x, y] = p.map(unsigned_zero);
        let [vx, vy] = v.map(unsigned_zero);
        start(out);
        let _ = write!(
            out,
            ",{i},{x},{y},{vx},{vy},{},{}",
            unsigned_zero(beta[i]),
            inliers[i]
        );
        out.push_str(if with_lines { ",,,,,\n" } else { "\n" });
    }
    let rows = sample.lines.iter().zip(sample.line_velocities).enumerate();
    for (j, (l, v)) in rows {
        let [rho, theta] = l.map(unsigned_zero);
        let [d_rho, d_theta] = v.map(unsigned_zero);
        start(out);
        let _ = writeln!(
            out,
            ",,,,,,,{},{j},{rho},{theta},{d_rho},{d_theta}",
            line_inliers[j]
        );
    }
}

/// One row per sample and point ([`features_csv_header`], [`features_csv_rows`]).
pub fn features_csv(body: &FeatureTrajectoriesResponse) -> String {
    let s = &body.samples;
    let mut out = features_csv_header(s.duration_s.is_some(), s.line_count > 0);
    out.reserve((s.points.len() + s.lines.len()) * 96);
    for k in 0..s.times.len() {
        let view = s.view(k);
        features_csv_rows(
            &mut out,
            &view,
            &body.beta,
            &body.inliers,
            &body.line_inliers,
        );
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
    /// The image of each line's two desired points, per sample and line: the segments
    /// drawn along the path.
    pub segments: Vec<[[f64; 2]; 2]>,
}

pub fn trajectories_svg(
    body: &FeatureTrajectoriesResponse,
    image_size: Option<[f64; 2]>,
    overlay: &InViewOverlay,
) -> String {
    let s = &body.samples;
    let (n, samples) = (s.point_count, s.times.len());
    let mut extent: Vec<[f64; 2]> = s.points.clone();
    extent.extend(overlay.segments.iter().flatten());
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
    for j in 0..s.line_count {
        doc = line_segments(doc, &panel, &overlay.segments, s.line_count, samples, j);
    }
    let items = trajectory_legend(image_size, overlay);
    let info_y = 200.0 + 18.0 * (items.len() as f64 - 5.0).max(0.0);
    doc = doc.add(legend(735.0, 80.0, &items));
    let info = [
        if s.line_count > 0 {
            format!("{n} points, {} lines, {samples} samples", s.line_count)
        } else {
            format!("{n} points, {samples} samples")
        },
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

/// Line `j` as its desired segment at six times along the path: faint in between, the
/// start dashed, the goal bold.
fn line_segments(
    mut doc: Document,
    panel: &Panel,
    segments: &[[[f64; 2]; 2]],
    lines: usize,
    samples: usize,
    j: usize,
) -> Document {
    if samples == 0 || segments.len() < samples * lines {
        return doc;
    }
    let colour = COLOURS[(j + 3) % COLOURS.len()];
    let last = samples - 1;
    let mut shown: Vec<usize> = (0..6).map(|s| s * last / 5).collect();
    shown.dedup();
    for k in shown {
        let [p, q] = segments[k * lines + j];
        let ((x1, y1), (x2, y2)) = (panel.map(p[0], p[1]), panel.map(q[0], q[1]));
        let (class, width, opacity, dash) = match k {
            0 => ("line-initial", 2.0, 1.0, Some("5 3")),
            k if k == last => ("line-desired", 3.0, 1.0, None),
            _ => ("line-along", 1.0, 0.35, None),
        };
        let mut segment = svg::node::element::Line::new()
            .set("class", class)
            .set("data-line", j)
            .set("x1", x1)
            .set("y1", y1)
            .set("x2", x2)
            .set("y2", y2)
            .set("stroke", colour)
            .set("stroke-width", width)
            .set("stroke-opacity", opacity);
        if let Some(d) = dash {
            segment = segment.set("stroke-dasharray", d);
        }
        doc = doc.add(segment);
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
    if !overlay.segments.is_empty() {
        items.push(("line at start", line_mark("#333", 2.0, Some("5 3"))));
        items.push(("line at goal", line_mark("#333", 3.0, None)));
    }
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

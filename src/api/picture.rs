//! What the pictures of both endpoints share: the SVG's panels, axes, marks and legend.

use std::fmt::Write as _;

use svg::node::element::{Circle, Group, Line, Rectangle, Text};

/// The most point-samples (samples × points; samples of a camera path) a picture draws:
/// more than a screen shows, and a picture is held whole while it is written.
pub const MAX_PICTURE_POINT_SAMPLES: usize = 100_000;

pub const COLOURS: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// A "nice" tick step for a span.
pub fn tick_step(span: f64, target: f64) -> f64 {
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

pub fn fmt_tick(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Bounds of a set of 2-D points, padded, never empty.
pub fn bounds(points: impl Iterator<Item = [f64; 2]>) -> [f64; 4] {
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
pub struct Panel {
    pub x0: f64,
    y0: f64,
    h: f64,
    b: [f64; 4],
    scale: f64,
    y_down: bool,
}

impl Panel {
    pub fn new(x0: f64, y0: f64, w: f64, h: f64, b: [f64; 4], y_down: bool) -> Self {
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

    pub fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let cx = self.x0 + (x - self.b[0]) * self.scale;
        let cy = if self.y_down {
            self.y0 + (y - self.b[1]) * self.scale
        } else {
            self.y0 + self.h - (y - self.b[1]) * self.scale
        };
        (cx, cy)
    }

    /// Frame, ticks and labels of the panel's axes.
    pub fn axes(&self, x_label: &str, y_label: &str) -> Group {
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
        g = self.x_ticks(g, top, used_h);
        g = self.y_ticks(g);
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

    /// The ticks and numbers of the x axis, on the edge the y axis starts from.
    fn x_ticks(&self, mut g: Group, top: f64, used_h: f64) -> Group {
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
        g
    }

    /// The ticks and numbers of the y axis, on the left.
    fn y_ticks(&self, mut g: Group) -> Group {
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
        g
    }
}

pub fn points_attr(pts: impl Iterator<Item = (f64, f64)>) -> String {
    let mut s = String::new();
    for (x, y) in pts {
        let _ = write!(s, "{x:.2},{y:.2} ");
    }
    s.trim_end().to_string()
}

/// The dot that marks where a point (or the camera) starts.
pub fn initial_mark(cx: f64, cy: f64, r: f64, fill: &str) -> Circle {
    Circle::new()
        .set("cx", cx)
        .set("cy", cy)
        .set("r", r)
        .set("fill", fill)
}

/// The open square that marks where a point (or the camera) must arrive.
pub fn desired_mark(cx: f64, cy: f64, half: f64, stroke: &str) -> Rectangle {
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
pub fn line_mark(stroke: &str, width: f64, dash: Option<&str>) -> Group {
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

pub fn legend(x: f64, y: f64, items: &[(&str, Group)]) -> Group {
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

//! Sampling the plan: sᵢ*(t) and its velocity at the requested times (eqs. (24)–(27)),
//! in reusable buffers, and the visibility check.

use super::plan::{Feature, FeaturePlan, Visibility};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::in_view::{self, Imaging, InView};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{PointArray, Vec3};
use crate::geometry::path::collineation::Motion;
use crate::geometry::path::collineation::{CameraPose, InitialPose};
use crate::geometry::path::speed::Speeds;
use crate::geometry::times::{timing_q, timing_q_dot, Times};

/// The sampled trajectories: `points` and `velocities` are row-major, sample by sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    pub times: Vec<f64>,
    pub point_count: usize,
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    /// Zᵢ(t)/Z*ᵢ, per sample and point.
    pub depth_ratios: Vec<f64>,
    pub visibility: Option<Visibility>,
    pub line_count: usize,
    /// (ρ, θ) per sample and line (docs/MATH.md, "Lines").
    pub lines: Vec<[f64; 2]>,
    /// (ρ̇, θ̇) per sample and line.
    pub line_velocities: Vec<[f64; 2]>,
    /// Zᵢ(t)/Z*ᵢ of the two desired points of each line, per sample and line.
    pub line_depth_ratios: Vec<[f64; 2]>,
    /// The image of the two desired points of each line (the segment that travels), per
    /// sample and line.
    pub line_points: Vec<[[f64; 2]; 2]>,
}

impl Trajectories {
    /// The points of sample `k`.
    pub fn sample_points(&self, k: usize) -> &[[f64; 2]] {
        &self.points[k * self.point_count..(k + 1) * self.point_count]
    }

    pub fn sample_velocities(&self, k: usize) -> &[[f64; 2]] {
        &self.velocities[k * self.point_count..(k + 1) * self.point_count]
    }

    pub fn sample_depth_ratios(&self, k: usize) -> &[f64] {
        &self.depth_ratios[k * self.point_count..(k + 1) * self.point_count]
    }

    /// The lines' (ρ, θ) of sample `k`.
    pub fn sample_lines(&self, k: usize) -> &[[f64; 2]] {
        &self.lines[k * self.line_count..(k + 1) * self.line_count]
    }

    pub fn sample_line_velocities(&self, k: usize) -> &[[f64; 2]] {
        &self.line_velocities[k * self.line_count..(k + 1) * self.line_count]
    }
}

impl FeaturePlan {
    /// Sample sᵢ*(t) and dsᵢ*/dt (per unit t, or per second when `duration_s` is given),
    /// with visibility when an image size is given.
    pub fn trajectories(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
    ) -> Result<Trajectories> {
        self.trajectories_until(times, duration_s, image_size, Deadline::NONE)
    }

    /// [`FeaturePlan::trajectories`], giving up at `deadline`.
    pub fn trajectories_until(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
    ) -> Result<Trajectories> {
        let (n, m) = (self.point_count, self.lines.len());
        let mut points = Vec::with_capacity(times.len() * n);
        let mut velocities = Vec::with_capacity(times.len() * n);
        let mut depth_ratios = Vec::with_capacity(times.len() * n);
        let mut lines = Vec::with_capacity(times.len() * m);
        let mut line_velocities = Vec::with_capacity(times.len() * m);
        let mut line_depth_ratios = Vec::with_capacity(times.len() * m);
        let mut line_points = Vec::with_capacity(times.len() * m);
        let visibility = self.sweep(times, duration_s, image_size, deadline, |s| {
            points.extend_from_slice(s.points());
            velocities.extend_from_slice(s.velocities());
            depth_ratios.extend_from_slice(s.depth_ratios());
            lines.extend_from_slice(&s.lines);
            line_velocities.extend_from_slice(&s.line_velocities);
            line_depth_ratios.extend_from_slice(&s.line_depth_ratios);
            line_points.extend(s.points[n..].chunks_exact(2).map(|e| [e[0], e[1]]));
        })?;
        Ok(Trajectories {
            times: times.iter().collect(),
            point_count: n,
            points,
            velocities,
            depth_ratios,
            visibility,
            line_count: m,
            lines,
            line_velocities,
            line_depth_ratios,
            line_points,
        })
    }

    /// Every sample computed and checked, none kept: whether the trajectories exist at
    /// every requested time, and their visibility. What an answer written piece by
    /// piece knows before its first byte ([`FeaturePlan::sample_at`] then gives each
    /// sample again, the same to the bit).
    pub fn check(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
    ) -> Result<Option<Visibility>> {
        self.sweep(times, duration_s, image_size, deadline, |_| {})
    }

    /// The number of points sampled.
    pub fn point_count(&self) -> usize {
        self.point_count
    }

    /// The number of lines sampled.
    pub fn line_count(&self) -> usize {
        self.lines.len()
    }

    /// The image positions each sample computes: the points and the two points of
    /// every line.
    pub fn tracked_count(&self) -> usize {
        self.desired_h.len()
    }

    /// sᵢ*(t) = hᵢ/hᵢ,₃ with hᵢ = G(t) x*ᵢ + βᵢ e(t), its derivative and the depth ratio
    /// hᵢ,₃ = Zᵢ(t)/Z*ᵢ (docs/MATH.md, the image trajectories), of every point at one `t`,
    /// appended to `out`; `per` scales the velocities (1 / duration). On a constrained
    /// path, the same of that path ([`in_view::Imaging`]).
    pub fn sample_at(&self, t: f64, per: f64, out: &mut SampleBuffers) -> Result<()> {
        out.point_count = self.point_count;
        self.sample_points(t, per, out)?;
        // Each line is the join of its two points (docs/MATH.md, "Lines").
        let n = self.point_count;
        let ends = out.points[n..]
            .chunks_exact(2)
            .zip(out.velocities[n..].chunks_exact(2))
            .zip(out.depth_ratios[n..].chunks_exact(2));
        for (j, (line, ((p, v), z))) in self.lines.iter().zip(ends).enumerate() {
            let Some((polar, rate)) = line.polar(p[0], p[1], v[0], v[1]) else {
                return Err(GeometryError::degenerate(
                    format!("lines[{j}]"),
                    format!("its two points meet at t = {t:?}: the line is undefined there"),
                ));
            };
            out.lines.push(polar);
            out.line_velocities.push(rate);
            out.line_depth_ratios.push([z[0], z[1]]);
        }
        Ok(())
    }

    /// The points' part of [`FeaturePlan::sample_at`], the lines' points included.
    fn sample_points(&self, t: f64, per: f64, out: &mut SampleBuffers) -> Result<()> {
        if let Some(c) = &self.constrained {
            let (imaging, path) = &**c;
            let pose = path.pose(t);
            for i in 0..imaging.point_count() {
                let p = imaging.image(&pose, i);
                out.push(i, t, p.s, [p.v[0] * per, p.v[1] * per], p.depth)?;
            }
            return Ok(());
        }
        let s = self.path.sample(t);
        let e0 = self.epipole.unwrap_or_else(Vec3::zeros);
        let (q, q_dot) = (timing_q(t), timing_q_dot(t));
        let e = e0 * (1.0 - q);
        let e_dot = e0 * (-q_dot);
        let (g, gd) = (&s.g, &s.g_dot);
        for (i, (x, &b)) in self.desired_h.iter().zip(&self.beta).enumerate() {
            // h = G x* + β e(t), ḣ = Ġ x* + β ė (x* has third coordinate 1).
            let hx = g.m11 * x.x + g.m12 * x.y + g.m13 + b * e.x;
            let hy = g.m21 * x.x + g.m22 * x.y + g.m23 + b * e.y;
            let hz = g.m31 * x.x + g.m32 * x.y + g.m33 + b * e.z;
            let dx = gd.m11 * x.x + gd.m12 * x.y + gd.m13 + b * e_dot.x;
            let dy = gd.m21 * x.x + gd.m22 * x.y + gd.m23 + b * e_dot.y;
            let dz = gd.m31 * x.x + gd.m32 * x.y + gd.m33 + b * e_dot.z;
            let near_focal_plane = hz.abs() <= 1e-12 * (hx.abs() + hy.abs() + hz.abs());
            if near_focal_plane || hz.is_nan() {
                return Err(GeometryError::degenerate(
                    "points",
                    format!("points[{i}] reaches the camera's focal plane at t = {t:?}: no image position exists there"),
                ));
            }
            let iz = 1.0 / hz;
            let (x_t, y_t) = (hx * iz, hy * iz);
            let vx = (dx - x_t * dz) * iz * per;
            let vy = (dy - y_t * dz) * iz * per;
            out.push(i, t, [x_t, y_t], [vx, vy], hz)?;
        }
        Ok(())
    }

    /// The speeds at t of the path the samples follow, per unit t: the fastest point's, and
    /// the camera's when there is a pose (docs/MATH.md, "Speed limits").
    pub fn speeds(&self, t: f64, buffers: &mut SampleBuffers) -> Speeds {
        buffers.clear();
        let pixel = match self.sample_at(t, 1.0, buffers) {
            Ok(()) => buffers
                .velocities
                .iter()
                .map(|v| v[0].hypot(v[1]))
                .fold(0.0, f64::max),
            Err(_) => f64::INFINITY,
        };
        let camera = match &self.constrained {
            Some(c) => {
                let p = c.1.pose(t);
                Some((p.omega.norm(), p.b_dot.norm()))
            }
            None => self.path.camera_speeds(t),
        };
        Speeds {
            pixel: Some(pixel),
            rotation: camera.map(|c| c.0),
            translation: camera.map(|c| c.1),
        }
    }

    /// The matches the estimation used: [`FeaturePlan::inliers`] less the duplicates
    /// robust estimation merged (what a replan holds).
    pub fn estimated(&self) -> &[bool] {
        &self.estimated
    }

    /// Whether a constrained path replaced the optimal one ([`FeaturePlan::keep_in_view`]).
    pub fn is_constrained(&self) -> bool {
        self.constrained.is_some()
    }

    /// The plan with the optimal path, whether or not a constrained one replaced it.
    pub fn optimal(&self) -> FeaturePlan {
        FeaturePlan {
            constrained: None,
            ..self.clone()
        }
    }

    /// The camera pose at t of the path the samples follow (needs a decomposition).
    pub fn camera_pose(&self, t: f64) -> Option<CameraPose> {
        match &self.constrained {
            Some(c) => Some(c.1.camera_pose(t)),
            None => self.path.camera_pose(t),
        }
    }

    /// Stage 7, on request: keep every inlier point `margin` px inside an image of `size`
    /// and in front of the camera for every t ([`in_view::keep_in_view`]). When the optimal
    /// path does not, the samples become those of the constrained path.
    pub fn keep_in_view(
        &mut self,
        k: &Intrinsics,
        size: [f64; 2],
        margin: f64,
        deadline: Deadline,
    ) -> Result<InView> {
        if !(margin.is_finite() && margin >= 0.0 && 2.0 * margin < size[0].min(size[1])) {
            return Err(GeometryError::invalid(
                "keep_in_view.margin_px",
                "must be a number ≥ 0 and less than half the image's width and height",
            ));
        }
        let pose = match (self.path.initial_pose(), self.path.motion()) {
            (Some(p), _) => *p,
            (None, Motion::None) => InitialPose {
                rotation: Vec3::zeros(),
                translation: Vec3::zeros(),
                normal: None,
            },
            (None, _) => {
                return Err(GeometryError::NeedsIntrinsics(
                    "keep_in_view needs the camera pose of a decomposition: the plan has none"
                        .into(),
                ))
            }
        };
        let n = self.point_count;
        let kept: PointArray<usize> = (0..self.desired_h.len())
            .filter(|&i| {
                if i < n {
                    self.inliers[i]
                } else {
                    self.lines[(i - n) / 2].inlier
                }
            })
            .collect();
        let pick = |v: &[f64]| kept.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let desired: Vec<Vec3> = kept.iter().map(|&i| self.desired_h[i]).collect();
        let inliers_only = Imaging::new(
            k,
            &pose,
            self.path.initial(),
            &desired,
            &pick(&self.beta),
            self.epipole,
        );
        let found = in_view::keep_in_view(&inliers_only, size, margin, deadline)?;
        if found.active {
            let all = Imaging::new(
                k,
                &pose,
                self.path.initial(),
                &self.desired_h,
                &self.beta,
                self.epipole,
            );
            self.constrained = Some(Box::new((all, found.path.clone())));
        }
        Ok(found)
    }

    /// Every sample, in order, handed to `sink`, with the visibility of all of them.
    fn sweep(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        deadline: Deadline,
        mut sink: impl FnMut(&SampleBuffers),
    ) -> Result<Option<Visibility>> {
        let n = self.desired_h.len();
        let per = duration_s.map_or(1.0, |d| 1.0 / d);
        let mut buffers = SampleBuffers::with_capacity(n);
        let mut margin = f64::INFINITY;
        let mut exits: Vec<Option<f64>> = vec![None; if image_size.is_some() { n } else { 0 }];
        for t in times.iter() {
            deadline.check()?;
            buffers.clear();
            self.sample_at(t, per, &mut buffers)?;
            if let Some([w, hgt]) = image_size {
                for (i, &[x_t, y_t]) in buffers.points.iter().enumerate() {
                    let m = x_t.min(w - x_t).min(y_t).min(hgt - y_t);
                    margin = margin.min(m);
                    if m < 0.0 && exits[i].is_none() {
                        exits[i] = Some(t);
                    }
                }
            }
            sink(&buffers);
        }
        Ok(image_size.map(|_| {
            let (points, ends) = exits.split_at(self.point_count);
            let points = points
                .iter()
                .enumerate()
                .filter_map(|(i, e)| e.map(|t| (Feature::Point(i), t)));
            // A line leaves when the first of its two points does.
            let lines = ends.chunks_exact(2).enumerate().filter_map(|(j, pair)| {
                let t = match (pair[0], pair[1]) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                };
                t.map(|t| (Feature::Line(j), t))
            });
            let exits: Vec<(Feature, f64)> = points.chain(lines).collect();
            Visibility {
                inside: exits.is_empty(),
                min_margin_px: margin,
                exits,
            }
        }))
    }
}

/// The samples of one time: every point's position, velocity and depth ratio (the
/// lines' two points after the points), and every line's (ρ, θ) and rate.
#[derive(Debug, Clone, Default)]
pub struct SampleBuffers {
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub depth_ratios: Vec<f64>,
    pub lines: Vec<[f64; 2]>,
    pub line_velocities: Vec<[f64; 2]>,
    pub line_depth_ratios: Vec<[f64; 2]>,
    /// How many of `points` are the points; the lines' follow.
    point_count: usize,
}

impl SampleBuffers {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            points: Vec::with_capacity(n),
            velocities: Vec::with_capacity(n),
            depth_ratios: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    pub fn clear(&mut self) {
        self.points.clear();
        self.velocities.clear();
        self.depth_ratios.clear();
        self.lines.clear();
        self.line_velocities.clear();
        self.line_depth_ratios.clear();
    }

    /// The points' positions (the lines' points left out).
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points[..self.point_count.min(self.points.len())]
    }

    pub fn velocities(&self) -> &[[f64; 2]] {
        &self.velocities[..self.point_count.min(self.velocities.len())]
    }

    pub fn depth_ratios(&self) -> &[f64] {
        &self.depth_ratios[..self.point_count.min(self.depth_ratios.len())]
    }

    /// One point's sample, refused when it is not finite.
    #[inline]
    fn push(&mut self, i: usize, t: f64, s: [f64; 2], v: [f64; 2], depth: f64) -> Result<()> {
        if !(s[0] + s[1] + v[0] + v[1] + depth).is_finite() {
            return Err(not_finite(i, t));
        }
        self.points.push(s);
        self.velocities.push(v);
        self.depth_ratios.push(depth);
        Ok(())
    }
}

/// The error of a sample that is not finite (out of the sampling loop: it is rare).
#[cold]
fn not_finite(i: usize, t: f64) -> GeometryError {
    GeometryError::degenerate(
        "points",
        format!("points[{i}] has no finite image position at t = {t:?}"),
    )
}

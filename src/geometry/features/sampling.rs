//! Sampling the plan: sᵢ*(t) and its velocity at the requested times (eqs. (24)–(27)),
//! in reusable buffers, and the visibility check.

use super::lines::cofactors;
use super::plan::{Feature, FeaturePlan, Visibility};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::in_view::{self, Imaging, InView, Pose};
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::{Mat3, PointArray, Vec3};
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
        let visibility = self.sweep(times, duration_s, image_size, false, deadline, |s| {
            points.extend_from_slice(s.points());
            velocities.extend_from_slice(s.velocities());
            depth_ratios.extend_from_slice(s.depth_ratios());
            lines.extend_from_slice(&s.lines);
            line_velocities.extend_from_slice(&s.line_velocities);
            line_depth_ratios.extend_from_slice(&s.line_depth_ratios);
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
        })
    }

    /// The image of each line's two desired points (the segment that travels), per
    /// sample and line: what a picture draws.
    pub fn line_segments_until(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        deadline: Deadline,
    ) -> Result<Vec<[[f64; 2]; 2]>> {
        let mut segments = Vec::with_capacity(times.len() * self.lines.len());
        self.sweep(times, duration_s, None, true, deadline, |s| {
            segments.extend_from_slice(&s.line_points)
        })?;
        Ok(segments)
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
        self.sweep(times, duration_s, image_size, false, deadline, |_| {})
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
    /// and each line as the join of its two points, written into `out`; `per` scales the
    /// velocities (1 / duration). On a constrained path, the same of that path
    /// ([`in_view::Imaging`]).
    pub fn sample_at(&self, t: f64, per: f64, out: &mut SampleBuffers) -> Result<()> {
        out.size_for(self.point_count, self.lines.len());
        if let Some(c) = &self.constrained {
            let (imaging, path) = &**c;
            let pose = path.pose(t);
            return self.fill(t, out, &OnConstrained { imaging, pose, per });
        }
        let s = self.path.sample(t);
        let e0 = self.epipole.unwrap_or_else(Vec3::zeros);
        let (q, q_dot) = (timing_q(t), timing_q_dot(t));
        let optimal = OnOptimal {
            cofactors: (!self.lines.is_empty()).then(|| {
                let (cof, cof_dot) = cofactors(&s.g, &s.g_dot);
                (cof, cof_dot * per)
            }),
            g: s.g,
            g_dot: s.g_dot,
            e: e0 * (1.0 - q),
            e_dot: e0 * (-q_dot),
            desired: &self.desired_h,
            beta: &self.beta,
            per,
        };
        self.fill(t, out, &optimal)
    }

    /// One sample into `out` (sized for it) from `path`: the points, then each line as
    /// the join of its two points, homogeneous (no division for them), and those points'
    /// images when `out` keeps them. No branch per point: the first unusable point (in
    /// that order), else the first line whose points meet, is the error.
    #[inline(always)]
    fn fill(&self, t: f64, out: &mut SampleBuffers, path: &impl TrackedAt) -> Result<()> {
        let n = self.point_count;
        let mut usable = true;
        let points = out.points.iter_mut().zip(&mut out.velocities);
        for (i, ((s, v), z)) in points.zip(&mut out.depth_ratios).enumerate() {
            let p = path.at(i);
            (*s, *v, *z) = (p.s, p.v, p.depth);
            usable &= p.usable();
        }
        let mut meet = None;
        let mut turns = std::mem::take(&mut out.turns);
        turns.clear();
        turns.resize(self.lines.len(), [0.0, 1.0]);
        let polar = out.lines.iter_mut().zip(&mut out.line_velocities);
        let slots = polar.zip(&mut out.line_depth_ratios);
        let on_plane = path.cofactors();
        for (j, (line, ((polar, rate), z))) in self.lines.iter().zip(slots).enumerate() {
            let (l, l_dot, depths) = match on_plane {
                Some((cof, cof_dot)) if line.on_plane() => {
                    let ls = &line.desired_line;
                    let depths = [path.depth(n + 2 * j), path.depth(n + 2 * j + 1)];
                    (cof * ls, cof_dot * ls, depths)
                }
                _ => {
                    let (h1, h1_dot) = path.homogeneous(n + 2 * j);
                    let (h2, h2_dot) = path.homogeneous(n + 2 * j + 1);
                    let l = h1.cross(&h2);
                    (l, h1_dot.cross(&h2) + h1.cross(&h2_dot), [h1.z, h2.z])
                }
            };
            *z = depths;
            // Each line is the join of its two points (docs/MATH.md, "Lines").
            match line.polar_turn(&l, &l_dot, depths[0] * depths[1] < 0.0) {
                Some((rho, turn, found)) => {
                    let [dr, dth] = found;
                    usable &= (rho + dr + dth + depths[0] + depths[1]).is_finite();
                    (*polar, *rate) = ([rho, 0.0], found);
                    turns[j] = turn;
                }
                None => {
                    meet.get_or_insert(j);
                }
            }
        }
        // The arctangents, in a loop of their own: independent, they overlap.
        // Without a branch; a turn past a quarter (rare) is redone with its quadrant.
        let mut past_quarter = false;
        for ((line, polar), &turn) in self.lines.iter().zip(&mut out.lines).zip(&turns) {
            polar[1] = line.theta_within_quarter(turn);
            past_quarter |= turn[1] <= 0.0;
        }
        if past_quarter {
            for ((line, polar), &turn) in self.lines.iter().zip(&mut out.lines).zip(&turns) {
                polar[1] = line.theta(turn);
            }
        }
        for polar in &out.lines {
            usable &= polar[1].is_finite();
        }
        out.turns = turns;
        if out.line_ends {
            let ends = out.line_points.iter_mut().zip(&mut out.line_end_velocities);
            for (j, (ends, rates)) in ends.enumerate() {
                let (a, b) = (path.at(n + 2 * j), path.at(n + 2 * j + 1));
                usable &= a.usable() & b.usable();
                (*ends, *rates) = ([a.s, b.s], [a.v, b.v]);
            }
        }
        if !usable {
            return Err(first_unusable(path, n, self.lines.len(), t));
        }
        match meet {
            Some(j) => Err(GeometryError::degenerate(
                format!("lines[{j}]"),
                format!("its two points meet at t = {t:?}: the line is undefined there"),
            )),
            None => Ok(()),
        }
    }

    /// The speeds at t of the path the samples follow, per unit t: the fastest point's, and
    /// the camera's when there is a pose (docs/MATH.md, "Speed limits").
    pub fn speeds(&self, t: f64, buffers: &mut SampleBuffers) -> Speeds {
        let pixel = match self.sample_at(t, 1.0, buffers) {
            Ok(()) => buffers
                .tracked_velocities()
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

    /// Every sample, in order, handed to `sink`, with the visibility of all of them; the
    /// images of the lines' points kept when asked (`line_ends`) or needed (visibility).
    fn sweep(
        &self,
        times: &Times,
        duration_s: Option<f64>,
        image_size: Option<[f64; 2]>,
        line_ends: bool,
        deadline: Deadline,
        mut sink: impl FnMut(&SampleBuffers),
    ) -> Result<Option<Visibility>> {
        let n = self.desired_h.len();
        let per = duration_s.map_or(1.0, |d| 1.0 / d);
        let mut buffers = SampleBuffers::with_capacity(n);
        if !line_ends && image_size.is_none() {
            buffers = buffers.without_line_ends();
        }
        let mut margin = f64::INFINITY;
        let mut exits: Vec<Option<f64>> = vec![None; if image_size.is_some() { n } else { 0 }];
        for t in times.iter() {
            deadline.check()?;
            self.sample_at(t, per, &mut buffers)?;
            if let Some([w, hgt]) = image_size {
                for (i, &[x_t, y_t]) in buffers.tracked_points().enumerate() {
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

/// The samples of one time: every point's position, velocity and depth ratio, every
/// line's (ρ, θ), rate and its two points' depth ratios, and unless left out
/// ([`SampleBuffers::without_line_ends`]) the images of those two points.
#[derive(Debug, Clone)]
pub struct SampleBuffers {
    pub points: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub depth_ratios: Vec<f64>,
    pub lines: Vec<[f64; 2]>,
    pub line_velocities: Vec<[f64; 2]>,
    pub line_depth_ratios: Vec<[f64; 2]>,
    /// The image of each line's two desired points (the segment that travels), and its
    /// velocity: empty without them.
    pub line_points: Vec<[[f64; 2]; 2]>,
    pub line_end_velocities: Vec<[[f64; 2]; 2]>,
    line_ends: bool,
    /// Each line's turn from θ(0), between the two passes of a sample.
    turns: Vec<[f64; 2]>,
}

impl Default for SampleBuffers {
    fn default() -> Self {
        Self {
            points: Vec::new(),
            velocities: Vec::new(),
            depth_ratios: Vec::new(),
            lines: Vec::new(),
            line_velocities: Vec::new(),
            line_depth_ratios: Vec::new(),
            line_points: Vec::new(),
            line_end_velocities: Vec::new(),
            line_ends: true,
            turns: Vec::new(),
        }
    }
}

impl SampleBuffers {
    /// Buffers for `n` tracked points (the points and the lines' two each).
    pub fn with_capacity(n: usize) -> Self {
        Self {
            points: Vec::with_capacity(n),
            velocities: Vec::with_capacity(n),
            depth_ratios: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    /// Without the images of the lines' points: what an answer holds needs only the
    /// lines, computed from those points homogeneous.
    pub fn without_line_ends(self) -> Self {
        Self {
            line_ends: false,
            ..self
        }
    }

    /// Every buffer at its length for `n` points and `m` lines (no work when it is).
    fn size_for(&mut self, n: usize, m: usize) {
        self.points.resize(n, [0.0; 2]);
        self.velocities.resize(n, [0.0; 2]);
        self.depth_ratios.resize(n, 0.0);
        self.lines.resize(m, [0.0; 2]);
        self.line_velocities.resize(m, [0.0; 2]);
        self.line_depth_ratios.resize(m, [0.0; 2]);
        let ends = if self.line_ends { m } else { 0 };
        self.line_points.resize(ends, [[0.0; 2]; 2]);
        self.line_end_velocities.resize(ends, [[0.0; 2]; 2]);
    }

    /// The points' positions (the lines' points left out).
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    pub fn velocities(&self) -> &[[f64; 2]] {
        &self.velocities
    }

    pub fn depth_ratios(&self) -> &[f64] {
        &self.depth_ratios
    }

    /// Every tracked point's position: the points, then each line's two (when kept).
    pub fn tracked_points(&self) -> impl Iterator<Item = &[f64; 2]> {
        self.points.iter().chain(self.line_points.iter().flatten())
    }

    /// Every tracked point's velocity, in the order of [`SampleBuffers::tracked_points`].
    pub fn tracked_velocities(&self) -> impl Iterator<Item = &[f64; 2]> {
        self.velocities
            .iter()
            .chain(self.line_end_velocities.iter().flatten())
    }
}

/// One tracked point at one t: what a sample holds of it.
#[derive(Debug, Clone, Copy)]
struct Tracked {
    s: [f64; 2],
    v: [f64; 2],
    depth: f64,
    /// On the camera's focal plane (to rounding): it has no image position.
    at_focal_plane: bool,
}

impl Tracked {
    #[inline(always)]
    fn usable(&self) -> bool {
        !self.at_focal_plane
            & (self.s[0] + self.s[1] + self.v[0] + self.v[1] + self.depth).is_finite()
    }
}

/// Tracked point i at one t of a path: the points, then each line's two.
trait TrackedAt {
    /// h, its third coordinate the depth ratio, and ḣ (times the velocities' scale).
    fn homogeneous(&self, i: usize) -> (Vec3, Vec3);

    /// The depth ratio h₃ alone.
    #[inline(always)]
    fn depth(&self, i: usize) -> f64 {
        self.homogeneous(i).0.z
    }

    /// cof(G(t)) and its rate (times the velocities' scale), where the lines on the
    /// reference plane move by them (docs/MATH.md, "Lines").
    fn cofactors(&self) -> Option<(&Mat3, &Mat3)> {
        None
    }

    /// The image of [`TrackedAt::homogeneous`] ([`in_view::ImagePoint::of`]).
    #[inline(always)]
    fn at(&self, i: usize) -> Tracked {
        let (h, h_dot) = self.homogeneous(i);
        let p = in_view::ImagePoint::of(&h, &h_dot);
        Tracked {
            s: p.s,
            v: p.v,
            depth: p.depth,
            at_focal_plane: at_focal_plane(&h),
        }
    }
}

/// On the camera's focal plane, to rounding: no image position.
#[inline(always)]
fn at_focal_plane(h: &Vec3) -> bool {
    h.z.abs() <= 1e-12 * (h.x.abs() + h.y.abs() + h.z.abs()) || h.z.is_nan()
}

/// The optimal path at t: G(t), Ġ(t), e(t), ė(t) and what each point adds.
struct OnOptimal<'a> {
    g: Mat3,
    g_dot: Mat3,
    /// cof(G) and its rate × `per`, when there are lines.
    cofactors: Option<(Mat3, Mat3)>,
    e: Vec3,
    e_dot: Vec3,
    desired: &'a [Vec3],
    beta: &'a [f64],
    per: f64,
}

impl TrackedAt for OnOptimal<'_> {
    /// h = G x* + β e(t), ḣ = Ġ x* + β ė (x* has third coordinate 1).
    #[inline(always)]
    fn homogeneous(&self, i: usize) -> (Vec3, Vec3) {
        let (x, b, g, gd) = (&self.desired[i], self.beta[i], &self.g, &self.g_dot);
        let (e, e_dot, per) = (&self.e, &self.e_dot, self.per);
        let h = Vec3::new(
            g.m11 * x.x + g.m12 * x.y + g.m13 + b * e.x,
            g.m21 * x.x + g.m22 * x.y + g.m23 + b * e.y,
            g.m31 * x.x + g.m32 * x.y + g.m33 + b * e.z,
        );
        let h_dot = Vec3::new(
            (gd.m11 * x.x + gd.m12 * x.y + gd.m13 + b * e_dot.x) * per,
            (gd.m21 * x.x + gd.m22 * x.y + gd.m23 + b * e_dot.y) * per,
            (gd.m31 * x.x + gd.m32 * x.y + gd.m33 + b * e_dot.z) * per,
        );
        (h, h_dot)
    }

    /// h₃ = G₃ x* + β e₃.
    #[inline(always)]
    fn depth(&self, i: usize) -> f64 {
        let (x, g) = (&self.desired[i], &self.g);
        g.m31 * x.x + g.m32 * x.y + g.m33 + self.beta[i] * self.e.z
    }

    fn cofactors(&self) -> Option<(&Mat3, &Mat3)> {
        self.cofactors.as_ref().map(|(c, d)| (c, d))
    }
}

/// A constrained path at one pose ([`in_view::Imaging`]).
struct OnConstrained<'a> {
    imaging: &'a Imaging,
    pose: Pose,
    per: f64,
}

impl TrackedAt for OnConstrained<'_> {
    #[inline(always)]
    fn homogeneous(&self, i: usize) -> (Vec3, Vec3) {
        let (h, h_dot) = self.imaging.homogeneous(&self.pose, i);
        (h, h_dot * self.per)
    }
}

/// The error of the first tracked point (`n` points, then `m` lines' two each) not
/// usable at t, else of the first line without a finite image: found again out of the
/// sampling loop, as it is rare.
#[cold]
#[inline(never)]
fn first_unusable(path: &impl TrackedAt, n: usize, m: usize, t: f64) -> GeometryError {
    let Some(i) = (0..n + 2 * m).find(|&i| !path.at(i).usable()) else {
        return GeometryError::degenerate(
            "lines",
            format!("a line has no finite image at t = {t:?}"),
        );
    };
    let (field, what) = if i < n {
        ("points".to_string(), format!("points[{i}]"))
    } else {
        let (j, end) = ((i - n) / 2, (i - n) % 2);
        (
            format!("lines[{j}]"),
            format!("desired point {end} of lines[{j}]"),
        )
    };
    let why = if path.at(i).at_focal_plane {
        format!(
            "{what} reaches the camera's focal plane at t = {t:?}: no image position exists there"
        )
    } else {
        format!("{what} has no finite image position at t = {t:?}")
    };
    GeometryError::degenerate(field, why)
}

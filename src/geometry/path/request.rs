//! A /collineation-path request, whole, in the core: check, plan the path G(t) of G0,
//! choose the duration under speed limits, and hold every sample to finiteness.

use crate::geometry::bounds::{finite_or, vector, Bounds};
use crate::geometry::deadline::Deadline;
use crate::geometry::error::Result;
use crate::geometry::intrinsics::Intrinsics;
use crate::geometry::linalg::Mat3;
use crate::geometry::path::collineation::{
    check_tolerance, CameraPose, CollineationPath, InitialCollineation, MotionRequest, PathSample,
    SelectionHints, DEFAULT_TOLERANCE,
};
use crate::geometry::path::speed::{self, SpeedLimits, Speeds, Timed};
use crate::geometry::times::{Times, Timing};

/// What a caller asks of the path: G0 and how to read it, the times, the speed limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PathRequest {
    pub g0: Mat3,
    pub motion: MotionRequest,
    pub k: Option<Mat3>,
    pub normal_hint: Option<[f64; 3]>,
    pub epipole: Option<[f64; 3]>,
    /// Relative tolerance of `motion = auto` ([`DEFAULT_TOLERANCE`] when not given).
    pub tolerance: Option<f64>,
    pub timing: Timing,
    pub limits: Option<SpeedLimits>,
}

/// The planned path and how to sample it: each sample is computed when it is read.
#[derive(Debug, Clone)]
pub struct PathPlan {
    pub path: CollineationPath,
    pub times: Times,
    /// The motion's duration: given, or chosen under the speed limits.
    pub duration: Option<f64>,
    /// The duration the speed limits chose, and which one binds.
    pub timed: Option<Timed>,
    /// Whether the samples carry the camera pose (K given and the path has one).
    pub has_camera: bool,
    pub deadline: Deadline,
}

/// The path of a request, every stage in order (docs/MATH.md, "The collineation path").
pub fn plan(req: PathRequest, bounds: &Bounds, deadline: Deadline) -> Result<PathPlan> {
    let (times, mut duration) = req.timing.resolve(bounds.max_samples)?;
    let k = req.k.map(|k| Intrinsics::new(k, "k")).transpose()?;
    let g0 = InitialCollineation::new(req.g0)?;
    let hints = SelectionHints {
        normal: req
            .normal_hint
            .map(|v| vector(v, "normal_hint"))
            .transpose()?,
        epipole: req.epipole.map(|v| vector(v, "epipole")).transpose()?,
        ..Default::default()
    };
    let tolerance = check_tolerance(req.tolerance.unwrap_or(DEFAULT_TOLERANCE))?;
    let path = CollineationPath::plan(&g0, req.motion, k.as_ref(), &hints, tolerance)?;
    finite_or(path.scale().is_finite(), "g0")?;
    let timed = speed::timed(req.limits.as_ref(), duration, deadline, |t| {
        let camera = path.camera_speeds(t);
        Speeds {
            pixel: None,
            rotation: camera.map(|s| s.0),
            translation: camera.map(|s| s.1),
        }
    })?;
    if let Some(t) = &timed {
        duration = Some(t.duration_s);
    }
    let has_camera = k.is_some() && path.camera_pose(0.0).is_some();
    Ok(PathPlan {
        path,
        times,
        duration,
        timed,
        has_camera,
        deadline,
    })
}

impl PathPlan {
    /// The sample at t, its rates per second when the duration is known.
    pub fn sample(&self, t: f64) -> PathSample {
        let mut s = self.path.sample(t);
        if let Some(d) = self.duration {
            s.g_dot *= 1.0 / d;
        }
        s
    }

    /// The camera pose at t, when the samples carry it.
    pub fn camera(&self, t: f64) -> Option<CameraPose> {
        self.has_camera.then(|| self.path.camera_pose(t)).flatten()
    }

    /// Every sample computed, none kept: `Ok` when each is finite, before an answer that
    /// is written piece by piece begins (a 422 naming `g0` otherwise). Gives up at the
    /// deadline.
    pub fn check(&self) -> Result<()> {
        for t in self.times.iter() {
            self.deadline.check()?;
            finite_or(self.sample_is_finite(t), "g0")?;
        }
        Ok(())
    }

    /// Whether the sample at t, and its camera pose, are finite.
    pub fn sample_is_finite(&self, t: f64) -> bool {
        self.sample(t).is_finite() && self.camera(t).is_none_or(|p| p.is_finite())
    }
}

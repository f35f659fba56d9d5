//! The state every handler reaches through `State<Arc<AppState>>`: the limits, the
//! readiness flag, the bytes request bodies may hold at once, the admission of the
//! planning requests, the bearer token and the metrics recorder.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusRecorder};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::admission::Admission;
use crate::config::Limits;
use crate::geometry::deadline::Deadline;

/// The request counter and the latency histogram (their names are in [`REQUESTS`] and
/// [`LATENCY`]), each server its own: several servers in one process keep theirs apart.
pub const REQUESTS: &str = "servopath_http_requests_total";
/// See [`REQUESTS`].
pub const LATENCY: &str = "servopath_http_request_duration_seconds";
/// Planning requests working now (timed-out ones still working included), and the bytes
/// of the work budget they hold: gauges set when /metrics is read.
pub const WORK_IN_FLIGHT: &str = "servopath_work_in_flight";
/// See [`WORK_IN_FLIGHT`].
pub const WORK_BUDGET_HELD: &str = "servopath_work_budget_held_bytes";
/// The latency histogram's upper bounds, in seconds.
const LATENCY_BUCKETS_S: [f64; 16] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
    5.0, 10.0,
];

/// Shared server state: read-only but for the readiness flag, the body budget and the
/// metrics.
pub struct AppState {
    pub limits: Limits,
    ready: AtomicBool,
    bodies: Arc<Semaphore>,
    pub admission: Admission,
    token: Option<Box<[u8]>>,
    pub metrics: PrometheusRecorder,
}

impl AppState {
    /// A ready server's state; `token`, when given, guards the planning routes.
    pub fn new(limits: Limits, token: Option<&str>) -> Arc<Self> {
        let metrics = PrometheusBuilder::new()
            .set_buckets_for_metric(Matcher::Full(LATENCY.into()), &LATENCY_BUCKETS_S)
            .map(PrometheusBuilder::build_recorder)
            // Only an empty bucket list is refused, and ours is not empty.
            .unwrap_or_else(|_| PrometheusBuilder::new().build_recorder());
        Arc::new(Self {
            limits,
            ready: AtomicBool::new(true),
            bodies: Arc::new(Semaphore::new(
                limits.body_budget_bytes.min(Semaphore::MAX_PERMITS),
            )),
            admission: Admission::new(limits.concurrency_limit, limits.work_budget_bytes),
            token: token.map(|t| t.as_bytes().into()),
            metrics,
        })
    }

    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::Relaxed)
    }

    /// From now on `/readyz` answers 503 (shutdown has begun).
    pub fn set_not_ready(&self) {
        self.ready.store(false, Ordering::Relaxed);
    }

    /// The bearer token the planning routes need, if any.
    pub fn token(&self) -> Option<&[u8]> {
        self.token.as_deref()
    }

    /// `bytes` more of the body budget, now or never: a body holds only what it has
    /// received, so that a client that declares much and sends little holds little.
    pub fn take_body_bytes(&self, bytes: usize) -> Option<OwnedSemaphorePermit> {
        let n = u32::try_from(bytes).ok()?;
        self.bodies.clone().try_acquire_many_owned(n).ok()
    }

    /// The deadline of a request that began now.
    pub fn deadline_from_now(&self) -> Deadline {
        Deadline::at(Instant::now() + self.limits.request_timeout)
    }
}

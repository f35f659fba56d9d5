//! Prometheus metrics: a request counter and a latency histogram by route and status
//! (recorded by the `Observe` service, `server/observe.rs`).

use std::collections::HashMap;

use metrics::{
    Counter, Histogram, Key, KeyName, Label, Level, Metadata, Recorder, SharedString, Unit,
};
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle, PrometheusRecorder};

use super::ROUTES;

const STATUSES: [u16; 11] = [200, 400, 401, 404, 405, 406, 413, 415, 422, 500, 503];
const REQUESTS: &str = "servopath_http_requests_total";
const LATENCY: &str = "servopath_http_request_duration_seconds";
static METADATA: Metadata<'static> =
    Metadata::new(module_path!(), Level::INFO, Some(module_path!()));

/// The request counter and latency histogram. Handles for the known routes and statuses
/// are registered up front, so that recording only touches atomics.
pub struct Metrics {
    recorder: PrometheusRecorder,
    handle: PrometheusHandle,
    known: HashMap<(&'static str, u16), (Counter, Histogram)>,
}

impl Metrics {
    pub fn new() -> Self {
        let buckets = [
            0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0,
            2.5, 5.0, 10.0,
        ];
        let recorder = PrometheusBuilder::new()
            .set_buckets(&buckets)
            .map(|b| b.build_recorder())
            .unwrap_or_else(|_| PrometheusBuilder::new().build_recorder());
        recorder.describe_counter(
            KeyName::from(REQUESTS),
            None,
            SharedString::from("HTTP requests by route and status"),
        );
        recorder.describe_histogram(
            KeyName::from(LATENCY),
            Some(Unit::Seconds),
            SharedString::from("HTTP request latency by route and status"),
        );
        let handle = recorder.handle();
        let mut m = Self {
            recorder,
            handle,
            known: HashMap::new(),
        };
        for route in ROUTES.iter().chain(["other"].iter()) {
            for status in STATUSES {
                let h = m.register(route, status);
                m.known.insert((route, status), h);
            }
        }
        m
    }

    fn register(&self, route: &'static str, status: u16) -> (Counter, Histogram) {
        let labels = vec![
            Label::new("route", route),
            Label::new("status", status.to_string()),
        ];
        (
            self.recorder
                .register_counter(&Key::from_parts(REQUESTS, labels.clone()), &METADATA),
            self.recorder
                .register_histogram(&Key::from_parts(LATENCY, labels), &METADATA),
        )
    }

    pub fn record(&self, route: &'static str, status: u16, seconds: f64) {
        match self.known.get(&(route, status)) {
            Some((c, h)) => {
                c.increment(1);
                h.record(seconds);
            }
            None => {
                let (c, h) = self.register(route, status);
                c.increment(1);
                h.record(seconds);
            }
        }
    }

    pub fn render(&self) -> String {
        self.handle.render()
    }

    pub fn upkeep(&self) {
        self.handle.run_upkeep();
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

/// The metrics label of a request path: its route when it is one of ours, else `other`.
/// (Every route is a literal path, so the URI path is the matched path.)
pub(super) fn route_label(path: &str) -> &'static str {
    ROUTES
        .iter()
        .find(|r| **r == path)
        .copied()
        .unwrap_or("other")
}

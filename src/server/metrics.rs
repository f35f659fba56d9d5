//! Prometheus metrics: a request counter and a latency histogram by route and status
//! (recorded by the `Observe` service, `server/observe.rs`), in the text exposition
//! format (version 0.0.4).
//!
//! Each route and status has a fixed-bucket histogram of atomic counts, so recording a
//! request is a few relaxed atomic additions: no lock and no allocation.
//!
//! Why not the `metrics` crate with `metrics-exporter-prometheus`, as before: its
//! histogram keeps every sample until an upkeep task drains it (every 5 s here), in
//! blocks it allocates as they fill, one every 64 requests. Issue 6 asks for no
//! per-request allocation beyond the response; `bench/allocs.sh` counted 23.01 per
//! request against 23.00 without it. Each drain also allocated about 250 times.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use super::ROUTES;

/// The statuses whose series exist from the start, for every route.
const STATUSES: [u16; 11] = [200, 400, 401, 404, 405, 406, 413, 415, 422, 500, 503];
/// The route label of a path that is none of [`ROUTES`].
const OTHER: &str = "other";
const REQUESTS: &str = "servopath_http_requests_total";
const LATENCY: &str = "servopath_http_request_duration_seconds";
/// The histogram's upper bounds (`le`), in seconds; a last bucket, `+Inf`, holds the rest.
const BUCKETS_S: [f64; 16] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
    5.0, 10.0,
];
/// [`BUCKETS_S`] in nanoseconds, the unit latencies are counted in.
const BUCKETS_NS: [u64; 16] = {
    let mut ns = [0; 16];
    let mut i = 0;
    while i < ns.len() {
        ns[i] = (BUCKETS_S[i] * 1e9 + 0.5) as u64;
        i += 1;
    }
    ns
};

/// The requests of one route and status: how many fell in each bucket (not cumulative;
/// the last is `+Inf`), and their latencies' sum. The request count is the buckets' sum.
#[derive(Default)]
struct Series {
    buckets: [AtomicU64; BUCKETS_NS.len() + 1],
    sum_ns: AtomicU64,
}

impl Series {
    fn record(&self, latency: Duration) {
        let ns = u64::try_from(latency.as_nanos()).unwrap_or(u64::MAX);
        let bucket = BUCKETS_NS.partition_point(|&bound| bound < ns);
        self.buckets[bucket].fetch_add(1, Ordering::Relaxed);
        self.sum_ns.fetch_add(ns, Ordering::Relaxed);
    }

    /// The cumulative counts (`le` each bound, then `+Inf`) and the sum in seconds, read
    /// now. (Concurrent requests may be counted in some buckets and not yet in others.)
    fn read(&self) -> ([u64; BUCKETS_NS.len() + 1], f64) {
        let mut cumulative = [0; BUCKETS_NS.len() + 1];
        let mut total = 0;
        for (c, b) in cumulative.iter_mut().zip(&self.buckets) {
            total += b.load(Ordering::Relaxed);
            *c = total;
        }
        let sum_s = self.sum_ns.load(Ordering::Relaxed) as f64 / 1e9;
        (cumulative, sum_s)
    }
}

/// The request counter and latency histogram of every route and status.
pub struct Metrics {
    /// Route `r` (index in [`ROUTES`], then [`OTHER`]) and status `s` (index in
    /// [`STATUSES`]) at `r * STATUSES.len() + s`.
    known: Vec<Series>,
    /// Statuses outside [`STATUSES`], added when first seen. None of servopath's answers
    /// has one; the lock is taken only for such a status.
    unusual: Mutex<Vec<(&'static str, u16, Series)>>,
}

impl Metrics {
    pub fn new() -> Self {
        Self {
            known: (0..(ROUTES.len() + 1) * STATUSES.len())
                .map(|_| Series::default())
                .collect(),
            unusual: Mutex::new(Vec::new()),
        }
    }

    /// Count a request of `route` answered with `status` after `latency`.
    pub fn record(&self, route: RouteLabel, status: u16, latency: Duration) {
        if let Some(s) = STATUSES.iter().position(|x| *x == status) {
            self.known[route.0 * STATUSES.len() + s].record(latency);
            return;
        }
        // A poisoned lock only means another thread panicked while recording; the counts
        // are atomics and still valid.
        let mut unusual = self.unusual.lock().unwrap_or_else(|e| e.into_inner());
        let route = route.name();
        match unusual.iter().find(|(r, s, _)| *r == route && *s == status) {
            Some((_, _, series)) => series.record(latency),
            None => {
                let series = Series::default();
                series.record(latency);
                unusual.push((route, status, series));
            }
        }
    }

    /// Every series, in the Prometheus text format: the counter, then the histogram.
    pub fn render(&self) -> String {
        let unusual = self.unusual.lock().unwrap_or_else(|e| e.into_inner());
        let known = ROUTES
            .iter()
            .chain([&OTHER])
            .flat_map(|r| STATUSES.iter().map(move |s| (*r, *s)))
            .zip(&self.known);
        let all: Vec<((&str, u16), &Series)> = known
            .chain(unusual.iter().map(|(r, s, series)| ((*r, *s), series)))
            .collect();
        let mut text = String::with_capacity(128 * all.len() * (BUCKETS_NS.len() + 4));
        // Writing to a `String` cannot fail.
        let _ = writeln!(text, "# HELP {REQUESTS} HTTP requests by route and status");
        let _ = writeln!(text, "# TYPE {REQUESTS} counter");
        let reads: Vec<_> = all.iter().map(|(_, series)| series.read()).collect();
        for (((route, status), _), (cumulative, _)) in all.iter().zip(&reads) {
            let total = cumulative[BUCKETS_NS.len()];
            let _ = writeln!(
                text,
                "{REQUESTS}{{route=\"{route}\",status=\"{status}\"}} {total}"
            );
        }
        let _ = writeln!(text);
        let _ = writeln!(
            text,
            "# HELP {LATENCY} HTTP request latency by route and status"
        );
        let _ = writeln!(text, "# TYPE {LATENCY} histogram");
        for (((route, status), _), (cumulative, sum_s)) in all.iter().zip(&reads) {
            let labels = format!("route=\"{route}\",status=\"{status}\"");
            for (bound, count) in BUCKETS_S.iter().zip(cumulative) {
                let _ = writeln!(text, "{LATENCY}_bucket{{{labels},le=\"{bound}\"}} {count}");
            }
            let total = cumulative[BUCKETS_NS.len()];
            let _ = writeln!(text, "{LATENCY}_bucket{{{labels},le=\"+Inf\"}} {total}");
            let _ = writeln!(text, "{LATENCY}_sum{{{labels}}} {sum_s}");
            let _ = writeln!(text, "{LATENCY}_count{{{labels}}} {total}");
        }
        text
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

/// The metrics label of a request: the index of its route in [`ROUTES`], or
/// `ROUTES.len()` for `other`. Found once per request, from its path ([`route_label`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RouteLabel(usize);

impl RouteLabel {
    /// The label's text: the route, or `other`.
    pub fn name(self) -> &'static str {
        ROUTES.get(self.0).copied().unwrap_or(OTHER)
    }
}

/// The metrics label of a request path: its route when it is one of ours, else `other`.
/// (Every route is a literal path, so the URI path is the matched path.)
pub(super) fn route_label(path: &str) -> RouteLabel {
    RouteLabel(
        ROUTES
            .iter()
            .position(|r| *r == path)
            .unwrap_or(ROUTES.len()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The value of the series line that starts with `key ` in `text`.
    fn value(text: &str, key: &str) -> Option<String> {
        let prefix = format!("{key} ");
        text.lines()
            .find_map(|l| l.strip_prefix(&prefix))
            .map(str::to_string)
    }

    fn ms(ms: f64) -> Duration {
        Duration::from_nanos((ms * 1e6).round() as u64)
    }

    #[test]
    fn buckets_are_cumulative_with_inclusive_bounds_and_the_sum_is_exact() {
        let m = Metrics::new();
        let route = "/collineation-path";
        let label = route_label(route);
        // 0.5 ms is on a bound: counted in `le="0.0005"`, not only in the next.
        for latency in [
            ms(0.05),
            ms(0.5),
            ms(0.7),
            ms(30.0),
            Duration::from_secs(11),
        ] {
            m.record(label, 200, latency);
        }
        m.record(label, 422, ms(1.0));
        let text = m.render();
        let series = |le: &str| {
            value(
                &text,
                &format!("{LATENCY}_bucket{{route=\"{route}\",status=\"200\",le=\"{le}\"}}"),
            )
        };
        let expected = [
            ("0.0001", "1"),
            ("0.00025", "1"),
            ("0.0005", "2"),
            ("0.001", "3"),
            ("0.025", "3"),
            ("0.05", "4"),
            ("10", "4"),
            ("+Inf", "5"),
        ];
        for (le, count) in expected {
            assert_eq!(series(le).as_deref(), Some(count), "le={le}\n{text}");
        }
        let labels = format!("{{route=\"{route}\",status=\"200\"}}");
        assert_eq!(
            value(&text, &format!("{LATENCY}_count{labels}")).as_deref(),
            Some("5")
        );
        assert_eq!(
            value(&text, &format!("{REQUESTS}{labels}")).as_deref(),
            Some("5")
        );
        let sum: f64 = value(&text, &format!("{LATENCY}_sum{labels}"))
            .unwrap()
            .parse()
            .unwrap();
        assert!((sum - 11.03125).abs() < 1e-12, "{sum}");
        let other = format!("{{route=\"{route}\",status=\"422\"}}");
        assert_eq!(
            value(&text, &format!("{REQUESTS}{other}")).as_deref(),
            Some("1")
        );
    }

    #[test]
    fn every_known_series_exists_from_the_start_and_unusual_statuses_are_added() {
        let m = Metrics::new();
        let text = m.render();
        let lines = |t: &str| t.lines().filter(|l| l.starts_with(REQUESTS)).count();
        assert_eq!(lines(&text), (ROUTES.len() + 1) * STATUSES.len());
        assert_eq!(
            value(
                &text,
                &format!("{REQUESTS}{{route=\"other\",status=\"404\"}}")
            )
            .as_deref(),
            Some("0")
        );
        m.record(route_label("/teapot"), 418, ms(2.0));
        m.record(route_label("/teapot"), 418, ms(3.0));
        let text = m.render();
        assert_eq!(lines(&text), (ROUTES.len() + 1) * STATUSES.len() + 1);
        assert_eq!(
            value(
                &text,
                &format!("{REQUESTS}{{route=\"other\",status=\"418\"}}")
            )
            .as_deref(),
            Some("2")
        );
        assert_eq!(
            value(
                &text,
                &format!("{LATENCY}_bucket{{route=\"other\",status=\"418\",le=\"0.0025\"}}")
            )
            .as_deref(),
            Some("1")
        );
    }

    #[test]
    fn the_text_is_prometheus_exposition_format() {
        let m = Metrics::new();
        m.record(route_label("/validate"), 200, ms(4.0));
        let text = m.render();
        let mut families = 0;
        for line in text.lines() {
            if line.is_empty() {
                continue;
            }
            if let Some(comment) = line.strip_prefix("# ") {
                let mut words = comment.splitn(3, ' ');
                let (kind, name) = (words.next().unwrap(), words.next().unwrap());
                assert!(kind == "HELP" || kind == "TYPE", "{line}");
                assert!(name == REQUESTS || name == LATENCY, "{line}");
                families += usize::from(kind == "TYPE");
                continue;
            }
            // name{labels} value, the value a number.
            let (series, value) = line.rsplit_once(' ').unwrap();
            assert!(value.parse::<f64>().is_ok_and(f64::is_finite), "{line}");
            let (name, labels) = series.split_once('{').unwrap();
            assert!(
                name.starts_with(REQUESTS) || name.starts_with(LATENCY),
                "{line}"
            );
            let labels = labels.strip_suffix('}').unwrap();
            for label in labels.split(',') {
                let (key, v) = label.split_once('=').unwrap();
                assert!(["route", "status", "le"].contains(&key), "{line}");
                assert!(
                    v.starts_with('"') && v.ends_with('"') && v.len() >= 2,
                    "{line}"
                );
            }
        }
        assert_eq!(families, 2);
    }
}

//! Command line and environment configuration.

use std::net::SocketAddr;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};

use crate::geometry::bounds::Bounds;

/// Per-request limits: what the HTTP layer enforces, and the core's [`Bounds`].
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Largest request body, in bytes (413 beyond).
    pub max_body_bytes: usize,
    /// Bytes that all request bodies being read may hold at once (503 beyond).
    pub body_budget_bytes: usize,
    /// Samples per request (422 beyond).
    pub max_samples: usize,
    /// Samples × points per request (422 beyond).
    pub max_output: usize,
    /// Reference calibrations per /validate request (422 beyond).
    pub max_references: usize,
    /// How long a request may take until its answer begins (503 beyond).
    pub request_timeout: Duration,
    /// Planning requests working at once (503 beyond).
    pub concurrency_limit: usize,
    /// Bytes the work of the planning requests may hold at once (503 beyond).
    pub work_budget_bytes: usize,
}

impl Limits {
    /// The limits the core enforces.
    pub fn bounds(&self) -> Bounds {
        Bounds {
            max_samples: self.max_samples,
            max_output: self.max_output,
            max_references: self.max_references,
        }
    }
}

/// Every default, once: the flags below and [`Config::default`] read these.
pub mod defaults {
    pub const BIND: &str = "127.0.0.1:8080";
    /// 1 MiB.
    pub const MAX_BODY_BYTES: usize = 1 << 20;
    /// 64 bodies of the largest size.
    pub const BODY_BUDGET_BYTES: usize = 64 << 20;
    /// A 100 s plan at 1 kHz; the work limit (samples × points) still applies.
    pub const MAX_SAMPLES: usize = 100_001;
    pub const MAX_OUTPUT: usize = 1_000_000;
    pub const MAX_REFERENCES: usize = 1_000;
    pub const REQUEST_TIMEOUT_S: f64 = 10.0;
    pub const CONCURRENCY_LIMIT: usize = 256;
    /// 256 MiB: with the body budget and the process itself, within a `memory: 512Mi` pod.
    pub const WORK_BUDGET_BYTES: usize = 256 << 20;
    pub const HEADER_TIMEOUT_S: f64 = 75.0;
    pub const SEND_TIMEOUT_S: f64 = 10.0;
    pub const SHUTDOWN_DELAY_S: f64 = 0.0;
    pub const SHUTDOWN_GRACE_S: f64 = 30.0;
    pub const LOG: &str = "info";
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

/// servopath: optimal image-space trajectories for visual servoing, over HTTP/JSON.
#[derive(Debug, Clone, Parser)]
#[command(name = "servopath", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub config: Config,
}

/// What to do (default: serve).
#[derive(Debug, Clone, Subcommand)]
pub enum Command {
    /// Serve HTTP (the default).
    Serve,
    /// Print the OpenAPI document (what openapi/openapi.json holds).
    Openapi,
    /// Ask a running server's /healthz on --bind; exit 0 when it answers 200.
    Healthcheck,
}

/// Server settings; every flag also reads an environment variable.
#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// Address to listen on.
    #[arg(long, env = "SERVOPATH_BIND", default_value = defaults::BIND, global = true)]
    pub bind: SocketAddr,
    /// Largest accepted request body, in bytes (413 beyond).
    #[arg(long, env = "SERVOPATH_MAX_BODY_BYTES", default_value_t = defaults::MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Bytes that all request bodies being read may hold at once, counted as they arrive
    /// (503 with Retry-After beyond).
    #[arg(long, env = "SERVOPATH_BODY_BUDGET_BYTES", default_value_t = defaults::BODY_BUDGET_BYTES)]
    pub body_budget_bytes: usize,
    /// Largest number of samples per request (422 beyond).
    #[arg(long, env = "SERVOPATH_MAX_SAMPLES", default_value_t = defaults::MAX_SAMPLES)]
    pub max_samples: usize,
    /// Largest samples × points per request (422 beyond).
    #[arg(long, env = "SERVOPATH_MAX_OUTPUT", default_value_t = defaults::MAX_OUTPUT)]
    pub max_output: usize,
    /// Largest number of reference calibrations per /validate request (422 beyond).
    #[arg(long, env = "SERVOPATH_MAX_REFERENCES", default_value_t = defaults::MAX_REFERENCES)]
    pub max_references: usize,
    /// Time until a request's answer begins, in seconds (503 beyond); its computation
    /// stops then too.
    #[arg(long, env = "SERVOPATH_REQUEST_TIMEOUT_S", default_value_t = defaults::REQUEST_TIMEOUT_S)]
    pub request_timeout_s: f64,
    /// Planning requests served at once, counted until their work has ended (a timed-out
    /// request's too); more get 503 with Retry-After instead of queueing.
    #[arg(long, env = "SERVOPATH_CONCURRENCY_LIMIT", default_value_t = defaults::CONCURRENCY_LIMIT)]
    pub concurrency_limit: usize,
    /// Bytes that the work of all planning requests may hold at once, each request's
    /// estimated from what it asks (points, samples, references, robust, uncertainty,
    /// keep_in_view, the representation): 503 with Retry-After beyond, 422 for a request
    /// that alone needs more.
    #[arg(long, env = "SERVOPATH_WORK_BUDGET_BYTES", default_value_t = defaults::WORK_BUDGET_BYTES)]
    pub work_budget_bytes: usize,
    /// Bearer token required by the three planning endpoints (none: open).
    #[arg(long, env = "SERVOPATH_AUTH_TOKEN", hide_env_values = true)]
    pub auth_token: Option<String>,
    /// Log format.
    #[arg(long, env = "SERVOPATH_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Log filter (tracing EnvFilter syntax).
    #[arg(long, env = "SERVOPATH_LOG", default_value = defaults::LOG)]
    pub log: String,
    /// Longest wait for a request's head (request line and headers), in seconds: a
    /// connection that sends none complete for this long is closed. Behind a proxy that
    /// keeps connections alive, keep it above the proxy's idle timeout.
    #[arg(long, env = "SERVOPATH_HEADER_TIMEOUT_S", default_value_t = defaults::HEADER_TIMEOUT_S)]
    pub header_timeout_s: f64,
    /// Longest time, in seconds, a client may leave sent data unacknowledged or its
    /// receive window closed (it stopped reading its answer, or its host went away)
    /// before its connection is aborted (TCP_USER_TIMEOUT; Linux only).
    #[arg(long, env = "SERVOPATH_SEND_TIMEOUT_S", default_value_t = defaults::SEND_TIMEOUT_S)]
    pub send_timeout_s: f64,
    /// After SIGTERM/SIGINT, seconds during which /readyz answers 503 while every
    /// request is still served (time for a load balancer to stop sending new ones).
    #[arg(long, env = "SERVOPATH_SHUTDOWN_DELAY_S", default_value_t = defaults::SHUTDOWN_DELAY_S)]
    pub shutdown_delay_s: f64,
    /// Then, the longest wait for requests in flight, in seconds.
    #[arg(long, env = "SERVOPATH_SHUTDOWN_GRACE_S", default_value_t = defaults::SHUTDOWN_GRACE_S)]
    pub shutdown_grace_s: f64,
    /// Worker threads of the runtime (default: one per core available to the process).
    #[arg(long, env = "SERVOPATH_THREADS")]
    pub threads: Option<usize>,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            bind: defaults::BIND
                .parse()
                .unwrap_or_else(|_| SocketAddr::from(([127, 0, 0, 1], 8080))),
            max_body_bytes: defaults::MAX_BODY_BYTES,
            body_budget_bytes: defaults::BODY_BUDGET_BYTES,
            max_samples: defaults::MAX_SAMPLES,
            max_output: defaults::MAX_OUTPUT,
            max_references: defaults::MAX_REFERENCES,
            request_timeout_s: defaults::REQUEST_TIMEOUT_S,
            concurrency_limit: defaults::CONCURRENCY_LIMIT,
            work_budget_bytes: defaults::WORK_BUDGET_BYTES,
            auth_token: None,
            log_format: LogFormat::Text,
            log: defaults::LOG.into(),
            header_timeout_s: defaults::HEADER_TIMEOUT_S,
            send_timeout_s: defaults::SEND_TIMEOUT_S,
            shutdown_delay_s: defaults::SHUTDOWN_DELAY_S,
            shutdown_grace_s: defaults::SHUTDOWN_GRACE_S,
            threads: None,
        }
    }
}

impl Config {
    /// Check values clap cannot.
    pub fn validate(&self) -> Result<(), String> {
        let seconds = |v: f64, name: &str, zero_ok: bool| {
            // `Duration::from_secs_f64` would panic on a value too large for a Duration.
            let sign_ok = v > 0.0 || (zero_ok && v == 0.0);
            if v.is_finite() && sign_ok && Duration::try_from_secs_f64(v).is_ok() {
                Ok(())
            } else {
                let bound = if zero_ok { ">= 0" } else { "> 0" };
                Err(format!("--{name} must be a number of seconds {bound}"))
            }
        };
        seconds(self.request_timeout_s, "request-timeout-s", false)?;
        seconds(self.shutdown_grace_s, "shutdown-grace-s", false)?;
        seconds(self.shutdown_delay_s, "shutdown-delay-s", true)?;
        seconds(self.header_timeout_s, "header-timeout-s", false)?;
        seconds(self.send_timeout_s, "send-timeout-s", false)?;
        if self.body_budget_bytes < self.max_body_bytes.min(u32::MAX as usize) {
            return Err("--body-budget-bytes must be at least --max-body-bytes".into());
        }
        if self.work_budget_bytes < 1 << 20 {
            return Err("--work-budget-bytes must be at least 1 MiB (1048576)".into());
        }
        if self.concurrency_limit == 0 {
            return Err("--concurrency-limit must be at least 1".into());
        }
        if self.threads == Some(0) {
            return Err("--threads must be at least 1".into());
        }
        if self.max_samples < 2 {
            return Err("--max-samples must be at least 2".into());
        }
        if self.auth_token.as_deref().is_some_and(str::is_empty) {
            return Err("--auth-token must not be empty".into());
        }
        Ok(())
    }

    /// The limits the handlers enforce.
    pub fn limits(&self) -> Limits {
        Limits {
            max_body_bytes: self.max_body_bytes,
            body_budget_bytes: self.body_budget_bytes,
            max_samples: self.max_samples,
            max_output: self.max_output,
            max_references: self.max_references,
            request_timeout: Duration::from_secs_f64(self.request_timeout_s),
            concurrency_limit: self.concurrency_limit,
            work_budget_bytes: self.work_budget_bytes,
        }
    }

    pub fn header_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.header_timeout_s)
    }

    pub fn send_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.send_timeout_s)
    }

    pub fn shutdown_delay(&self) -> Duration {
        Duration::from_secs_f64(self.shutdown_delay_s)
    }

    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs_f64(self.shutdown_grace_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_refuses_what_clap_lets_through() {
        assert_eq!(Config::default().validate(), Ok(()));
        let bad = [
            Config {
                threads: Some(0),
                ..Config::default()
            },
            Config {
                concurrency_limit: 0,
                ..Config::default()
            },
            Config {
                work_budget_bytes: 1000,
                ..Config::default()
            },
            Config {
                request_timeout_s: f64::NAN,
                ..Config::default()
            },
            Config {
                max_samples: 1,
                ..Config::default()
            },
            Config {
                header_timeout_s: 0.0,
                ..Config::default()
            },
            Config {
                shutdown_grace_s: 1e300,
                ..Config::default()
            },
            Config {
                send_timeout_s: -1.0,
                ..Config::default()
            },
            Config {
                body_budget_bytes: 1000,
                ..Config::default()
            },
            Config {
                shutdown_delay_s: -1.0,
                ..Config::default()
            },
        ];
        let flags = [
            "--threads",
            "--concurrency-limit",
            "--work-budget-bytes",
            "--request-timeout-s",
            "--max-samples",
            "--header-timeout-s",
            "--shutdown-grace-s",
            "--send-timeout-s",
            "--body-budget-bytes",
            "--shutdown-delay-s",
        ];
        for (config, flag) in bad.iter().zip(flags) {
            let e = config.validate().unwrap_err();
            assert!(e.starts_with(flag), "{e}");
        }
        let one = Config {
            threads: Some(1),
            shutdown_delay_s: 0.0,
            ..Config::default()
        };
        assert_eq!(one.validate(), Ok(()));
    }

    #[test]
    fn the_readme_lists_every_flag_and_no_other() {
        use clap::CommandFactory;
        let readme = include_str!("../README.md");
        let table: Vec<&str> = readme
            .lines()
            .filter_map(|l| l.strip_prefix("| `--"))
            .filter_map(|l| l.split('`').next())
            .collect();
        let flags: Vec<String> = Cli::command()
            .get_arguments()
            .filter_map(|a| a.get_long().map(str::to_string))
            .filter(|f| f != "help" && f != "version")
            .collect();
        for flag in &flags {
            assert!(table.contains(&flag.as_str()), "README lacks --{flag}");
        }
        for row in &table {
            assert!(
                flags.iter().any(|f| f == row),
                "README lists --{row}, which is no flag"
            );
        }
    }

    #[test]
    fn the_flags_default_to_the_defaults() {
        let parsed = Cli::try_parse_from(["servopath"]).unwrap().config;
        let default = Config::default();
        assert_eq!(format!("{parsed:?}"), format!("{default:?}"));
    }
}

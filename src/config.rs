//! Command line and environment configuration.

use std::net::SocketAddr;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};

use crate::api::errors::{DEFAULT_BODY_BUDGET_BYTES, DEFAULT_MAX_BODY_BYTES};
use crate::server::connections::{DEFAULT_HEADER_TIMEOUT, DEFAULT_SEND_TIMEOUT};

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

/// Whether the connection workers take turns on the cores while one is crowded
/// (`src/server/turns.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CoreTurns {
    /// When the process may use exactly as many cores as there are workers (at least two).
    Auto,
    /// Never: the kernel alone places the workers.
    Off,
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
    #[arg(
        long,
        env = "SERVOPATH_BIND",
        default_value = "127.0.0.1:8080",
        global = true
    )]
    pub bind: SocketAddr,
    /// Largest accepted request body, in bytes (413 beyond).
    #[arg(long, env = "SERVOPATH_MAX_BODY_BYTES", default_value_t = DEFAULT_MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Bytes that the request bodies over 64 KiB may hold at once while they are read;
    /// more wait their turn, within the request timeout (503 beyond).
    #[arg(long, env = "SERVOPATH_BODY_BUDGET_BYTES", default_value_t = DEFAULT_BODY_BUDGET_BYTES)]
    pub body_budget_bytes: usize,
    /// Largest number of samples per request (422 beyond).
    #[arg(long, env = "SERVOPATH_MAX_SAMPLES", default_value_t = 10_000)]
    pub max_samples: usize,
    /// Largest samples × points per request (422 beyond).
    #[arg(long, env = "SERVOPATH_MAX_OUTPUT", default_value_t = 1_000_000)]
    pub max_output: usize,
    /// Request timeout in seconds (503 beyond).
    #[arg(long, env = "SERVOPATH_REQUEST_TIMEOUT_S", default_value_t = 10.0)]
    pub request_timeout_s: f64,
    /// Requests computed at once; more get 503 with Retry-After instead of queueing.
    #[arg(long, env = "SERVOPATH_CONCURRENCY_LIMIT", default_value_t = 256)]
    pub concurrency_limit: usize,
    /// Bearer token required by the three planning endpoints (none: open).
    #[arg(long, env = "SERVOPATH_AUTH_TOKEN", hide_env_values = true)]
    pub auth_token: Option<String>,
    /// Log format.
    #[arg(long, env = "SERVOPATH_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Log filter (tracing EnvFilter syntax).
    #[arg(long, env = "SERVOPATH_LOG", default_value = "info")]
    pub log: String,
    /// Longest wait for a request's head (request line and headers), in seconds: a
    /// connection that sends none complete for this long is closed. The wait starts when
    /// a connection is ready for its next request, so it also closes kept-alive
    /// connections idle for this long (behind a proxy that keeps connections alive, keep
    /// it above the proxy's idle timeout).
    #[arg(long, env = "SERVOPATH_HEADER_TIMEOUT_S", default_value_t = DEFAULT_HEADER_TIMEOUT.as_secs_f64())]
    pub header_timeout_s: f64,
    /// Longest time, in seconds, a client may leave sent data unacknowledged or its
    /// receive window closed (it stopped reading its answer, or its host went away)
    /// before its connection is aborted (TCP_USER_TIMEOUT; Linux only).
    #[arg(long, env = "SERVOPATH_SEND_TIMEOUT_S", default_value_t = DEFAULT_SEND_TIMEOUT.as_secs_f64())]
    pub send_timeout_s: f64,
    /// Longest wait for requests in flight after SIGTERM/SIGINT, in seconds.
    #[arg(long, env = "SERVOPATH_SHUTDOWN_GRACE_S", default_value_t = 30.0)]
    pub shutdown_grace_s: f64,
    /// Threads that serve connections, each connection whole on one of them (default:
    /// one per core available to the process)
    #[arg(long, env = "SERVOPATH_WORKERS")]
    pub workers: Option<usize>,
    /// While another process crowds one core, the workers take turns on the cores, so
    /// that all connections wait alike (auto: when the process may use exactly as many
    /// cores as there are workers; Linux only)
    #[arg(long, env = "SERVOPATH_CORE_TURNS", value_enum, default_value_t = CoreTurns::Auto)]
    pub core_turns: CoreTurns,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
            body_budget_bytes: DEFAULT_BODY_BUDGET_BYTES,
            max_samples: 10_000,
            max_output: 1_000_000,
            request_timeout_s: 10.0,
            concurrency_limit: 256,
            auth_token: None,
            log_format: LogFormat::Text,
            log: "info".into(),
            header_timeout_s: DEFAULT_HEADER_TIMEOUT.as_secs_f64(),
            send_timeout_s: DEFAULT_SEND_TIMEOUT.as_secs_f64(),
            shutdown_grace_s: 30.0,
            workers: None,
            core_turns: CoreTurns::Auto,
        }
    }
}

impl Config {
    /// Check values clap cannot.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |v: f64, name: &str| {
            // `Duration::from_secs_f64` would panic on a value too large for a Duration.
            if v.is_finite() && v > 0.0 && Duration::try_from_secs_f64(v).is_ok() {
                Ok(())
            } else {
                Err(format!("--{name} must be a number of seconds > 0"))
            }
        };
        positive(self.request_timeout_s, "request-timeout-s")?;
        positive(self.shutdown_grace_s, "shutdown-grace-s")?;
        positive(self.header_timeout_s, "header-timeout-s")?;
        positive(self.send_timeout_s, "send-timeout-s")?;
        if self.body_budget_bytes == 0 {
            return Err("--body-budget-bytes must be at least 1".into());
        }
        if self.concurrency_limit == 0 {
            return Err("--concurrency-limit must be at least 1".into());
        }
        if self.workers == Some(0) {
            return Err("--workers must be at least 1".into());
        }
        if self.max_samples < 2 {
            return Err("--max-samples must be at least 2".into());
        }
        if self.auth_token.as_deref().is_some_and(str::is_empty) {
            return Err("--auth-token must not be empty".into());
        }
        Ok(())
    }

    pub fn request_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.request_timeout_s)
    }

    pub fn header_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.header_timeout_s)
    }

    pub fn send_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.send_timeout_s)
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
                workers: Some(0),
                ..Config::default()
            },
            Config {
                concurrency_limit: 0,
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
                body_budget_bytes: 0,
                ..Config::default()
            },
        ];
        let flags = [
            "--workers",
            "--concurrency-limit",
            "--request-timeout-s",
            "--max-samples",
            "--header-timeout-s",
            "--shutdown-grace-s",
            "--send-timeout-s",
            "--body-budget-bytes",
        ];
        for (config, flag) in bad.iter().zip(flags) {
            let e = config.validate().unwrap_err();
            assert!(e.starts_with(flag), "{e}");
        }
        let one = Config {
            workers: Some(1),
            ..Config::default()
        };
        assert_eq!(one.validate(), Ok(()));
    }

    #[test]
    fn core_turns_are_on_unless_turned_off() {
        let parse = |args: &[&str]| Cli::try_parse_from(args).unwrap().config.core_turns;
        assert_eq!(parse(&["servopath"]), CoreTurns::Auto);
        assert_eq!(parse(&["servopath", "--core-turns", "off"]), CoreTurns::Off);
        assert!(Cli::try_parse_from(["servopath", "--core-turns", "on"]).is_err());
    }
}

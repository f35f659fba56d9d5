//! The `servopath` binary: serve (default), print the OpenAPI document, or check health.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use servopath::config::{Cli, Command, Config, LogFormat};
use tracing_subscriber::EnvFilter;

fn init_logging(config: &Config) {
    let filter = EnvFilter::try_new(&config.log).unwrap_or_else(|_| EnvFilter::new("info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi);
    match config.log_format {
        LogFormat::Json => builder.json().init(),
        LogFormat::Text => builder.init(),
    }
}

/// GET /healthz on the configured address with nothing but std (for container health checks).
fn healthcheck(bind: SocketAddr) -> ExitCode {
    let mut addr = bind;
    if addr.ip().is_unspecified() {
        addr.set_ip(if addr.is_ipv4() {
            [127, 0, 0, 1].into()
        } else {
            std::net::Ipv6Addr::LOCALHOST.into()
        });
    }
    let check = || -> std::io::Result<bool> {
        let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(2))?;
        s.set_read_timeout(Some(Duration::from_secs(2)))?;
        write!(
            s,
            "GET /healthz HTTP/1.0\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
        )?;
        let mut buf = [0u8; 64];
        let n = s.read(&mut buf)?;
        let head = String::from_utf8_lossy(&buf[..n]);
        Ok(head.starts_with("HTTP/1.1 200") || head.starts_with("HTTP/1.0 200"))
    };
    match check() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            eprintln!("servopath healthcheck: {addr}/healthz did not answer 200");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("servopath healthcheck: {addr}: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Serve) {
        Command::Openapi => {
            print!("{}", servopath::api::routes::openapi_json());
            ExitCode::SUCCESS
        }
        Command::Healthcheck => healthcheck(cli.config.bind),
        Command::Serve => {
            let config = cli.config;
            if let Err(e) = config.validate() {
                eprintln!("servopath: {e}");
                return ExitCode::from(2);
            }
            init_logging(&config);
            let mut builder = tokio::runtime::Builder::new_multi_thread();
            if let Some(threads) = config.threads {
                builder.worker_threads(threads);
            }
            let runtime = match builder.enable_all().build() {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("servopath: cannot start the runtime: {e}");
                    return ExitCode::FAILURE;
                }
            };
            runtime.block_on(async move {
                let listener = match tokio::net::TcpListener::bind(config.bind).await {
                    Ok(l) => l,
                    Err(e) => {
                        tracing::error!("cannot listen on {}: {e}", config.bind);
                        return ExitCode::FAILURE;
                    }
                };
                let addr = listener
                    .local_addr()
                    .map(|a| a.to_string())
                    .unwrap_or_else(|_| config.bind.to_string());
                tracing::info!(address = %addr, "servopath listening on http://{addr}");
                match servopath::server::serve(
                    listener,
                    config,
                    servopath::server::shutdown_signal(),
                )
                .await
                {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => {
                        tracing::error!("server error: {e}");
                        ExitCode::FAILURE
                    }
                }
            })
        }
    }
}

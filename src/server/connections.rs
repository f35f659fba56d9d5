//! Connections: accepted on the caller's runtime, each then served whole by one of
//! `workers` single-threaded runtimes (tokio-util's `LocalPoolHandle`, which hands a new
//! connection to the worker with the fewest), with graceful shutdown (hyper-util's).
//!
//! Why not tokio's work-stealing runtime, which `axum::serve` uses: on two cores shared
//! with the load generator, 64 connections to it saw a wider spread of latencies. Side by
//! side at 64 connections (`bench/README.md`, "Connections pinned to workers"), pinning
//! took the p99 / mean of /collineation-path from 1.86 to 1.77 (medians of 6 runs) and of
//! /feature-trajectories from 1.79 to 1.59, with as many requests/s or more. A request
//! too large to compute inline still goes to the blocking pool (`api/handlers.rs`,
//! `compute`), so that it does not hold up the other connections of its worker.

use std::convert::Infallible;
use std::future::Future;
use std::io;
use std::pin::pin;
use std::time::Duration;

use axum::body::Body;
use axum::extract::Request;
use axum::response::Response;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::TokioIo;
use hyper_util::server::graceful::{GracefulShutdown, Watcher};
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tokio_util::task::LocalPoolHandle;
use tower::{Service, ServiceExt};

/// The number of connection workers when none is configured: one per core this process
/// may use (`available_parallelism` follows the container's CPU quota).
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Serve `service` to every connection `listener` accepts, on `workers` threads, until
/// `shutdown` resolves; then stop accepting and wait for the connections in flight to
/// finish their current request (the caller bounds that wait).
pub async fn serve_connections<S>(
    listener: TcpListener,
    service: S,
    workers: usize,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()>
where
    S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
    S::Future: Send,
{
    let pool = LocalPoolHandle::new(workers.max(1));
    let graceful = GracefulShutdown::new();
    let mut shutdown = pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((tcp, _)) => hand_over(&pool, tcp, service.clone(), graceful.watcher()),
                Err(e) => accept_failed(e).await,
            },
            () = &mut shutdown => break,
        }
    }
    drop(listener);
    graceful.shutdown().await;
    Ok(())
}

/// Move `tcp` to the least busy worker and serve it there.
fn hand_over<S>(pool: &LocalPoolHandle, tcp: TcpStream, service: S, watcher: Watcher)
where
    S: Service<Request, Response = Response, Error = Infallible> + Clone + Send + 'static,
    S::Future: Send,
{
    // Responses are written whole; without TCP_NODELAY the tail segment of a large one
    // waits for the client's ACK of the first (Nagle).
    let _ = tcp.set_nodelay(true);
    // A tokio socket belongs to the runtime that accepted it: it crosses over as a std one.
    let tcp = match tcp.into_std() {
        Ok(tcp) => tcp,
        Err(e) => return tracing::debug!("cannot hand a connection over: {e}"),
    };
    pool.spawn_pinned(move || async move {
        let tcp = match TcpStream::from_std(tcp) {
            Ok(tcp) => tcp,
            Err(e) => return tracing::debug!("cannot take a connection over: {e}"),
        };
        let service = TowerToHyperService::new(
            service.map_request(|req: Request<Incoming>| req.map(Body::new)),
        );
        // HTTP/1.1, as `axum::serve` speaks it without axum's `http2` feature.
        let connection = http1::Builder::new().serve_connection(TokioIo::new(tcp), service);
        if let Err(e) = watcher.watch(connection).await {
            tracing::trace!("connection ended: {e}");
        }
    });
}

/// A failed accept: the client's problem (it reset before we accepted) is skipped; the
/// server's (out of file descriptors) is logged and waited out, as `axum::serve` does.
async fn accept_failed(e: io::Error) {
    use io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    if matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    ) {
        return;
    }
    tracing::error!("accept failed: {e}; retrying in 1 s");
    tokio::time::sleep(Duration::from_secs(1)).await;
}

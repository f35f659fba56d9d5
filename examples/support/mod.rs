//! What the load test's example servers (`ceiling`, `prerendered`) share: they are
//! served as servopath serves (`src/server/connections.rs`), with as many workers
//! (`SERVOPATH_WORKERS`, as servopath reads it, or one per core).

use axum::Router;

/// Bind `addr`, say so on stdout as `name`, and serve `app` until the process is killed.
pub async fn serve(name: &str, addr: &str, app: Router) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    println!("{name} listening on http://{}", listener.local_addr()?);
    let workers = std::env::var("SERVOPATH_WORKERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(servopath::server::connections::default_workers);
    servopath::server::connections::serve_connections(
        listener,
        app,
        servopath::server::connections::Serving::with_workers(workers),
        std::future::pending(),
    )
    .await
}

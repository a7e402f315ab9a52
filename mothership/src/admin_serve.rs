//! The admin API's accept loop, bounded so a slow or hostile client cannot starve the daemon:
//! at most [`ServeLimits::max_connections`] connections at once (the rest wait in the kernel's
//! backlog, holding no file handle of ours, so the journal always has handles to write with),
//! a deadline for a request's headers and one for the whole connection (headers, body and the
//! answer), and one request per connection (no idle keep-alive connection holds a slot).

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

/// Bounds of the admin server.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeLimits {
    pub max_connections: usize,
    /// A client must have sent its whole request head within this.
    pub header_timeout: Duration,
    /// And be answered within this, body included, or the connection is closed.
    pub connection_timeout: Duration,
}

impl Default for ServeLimits {
    fn default() -> Self {
        Self {
            max_connections: 32,
            header_timeout: Duration::from_secs(5),
            connection_timeout: Duration::from_secs(15),
        }
    }
}

/// Serves `router` on `listener` within `limits`, until the task is dropped.
pub async fn serve(listener: TcpListener, router: Router, limits: ServeLimits) {
    let slots = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    loop {
        // A slot first, then accept: past the cap, connections wait unaccepted.
        let Ok(slot) = slots.clone().acquire_owned().await else {
            return;
        };
        let (stream, peer) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                // Out of file handles (EMFILE) and the like: say so, back off, go on.
                tracing::warn!("admin API: accept failed: {e}");
                drop(slot);
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let service = TowerToHyperService::new(router.clone());
        tokio::spawn(async move {
            let _slot = slot;
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout)
                .keep_alive(false)
                .serve_connection(TokioIo::new(stream), service);
            match tokio::time::timeout(limits.connection_timeout, conn).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::debug!(%peer, "admin API connection: {e}"),
                Err(_) => tracing::debug!(%peer, "admin API connection closed: too slow"),
            }
        });
    }
}

//! The admin API's accept loop, bounded so a slow or hostile client cannot starve the daemon:
//! at most [`ServeLimits::max_connections`] connections at once (the rest wait in the kernel's
//! backlog, holding no file handle of ours, so the journal always has handles to write with),
//! a deadline for a request's headers and one for the whole connection (headers, body and the
//! answer), and one request per connection (no idle keep-alive connection holds a slot).
//!
//! A handler that answers with a long-lived stream (the map's server-sent events) claims its
//! connection with the [`Streaming`] extension every request carries: the connection deadline
//! then no longer applies once the answer has started, but the stream is cut when its client
//! stops reading it for [`ServeLimits::stream_stall`], and at most
//! [`ServeLimits::max_streams`] streams live at once, each holding one of the connection slots.

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio::time::Instant;

/// Bounds of the admin server.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeLimits {
    pub max_connections: usize,
    /// A client must have sent its whole request head within this.
    pub header_timeout: Duration,
    /// And be answered within this, body included, or the connection is closed; a streamed
    /// answer (see [`Streaming`]) is exempt once it has started.
    pub connection_timeout: Duration,
    /// Streams open at once (each also counts against `max_connections`); more are refused.
    pub max_streams: usize,
    /// A stream whose client has taken nothing of it for this long is closed.
    pub stream_stall: Duration,
}

impl Default for ServeLimits {
    fn default() -> Self {
        Self {
            max_connections: 32,
            header_timeout: Duration::from_secs(5),
            connection_timeout: Duration::from_secs(15),
            max_streams: 16,
            stream_stall: Duration::from_secs(10),
        }
    }
}

/// What the connection's watchdog does when it wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Let it run; look again after this long.
    Keep(Duration),
    /// Not answered within the connection deadline and not a stream.
    TooSlow,
    /// A stream its client stopped reading.
    Stalled,
}

/// The connection limit rule: `age` since the connection was accepted; `idle` since its stream
/// last handed its client something, when the answer is a stream.
pub fn verdict(limits: &ServeLimits, age: Duration, idle: Option<Duration>) -> Verdict {
    match idle {
        None if age >= limits.connection_timeout => Verdict::TooSlow,
        None => Verdict::Keep(limits.connection_timeout - age),
        Some(i) if i >= limits.stream_stall => Verdict::Stalled,
        Some(i) => Verdict::Keep(limits.stream_stall - i),
    }
}

#[derive(Debug)]
struct Conn {
    started: Instant,
    streaming: AtomicBool,
    /// Milliseconds from `started` to the stream's last item.
    last_item_ms: AtomicU64,
}

impl Conn {
    fn idle(&self) -> Option<Duration> {
        self.streaming.load(Ordering::Acquire).then(|| {
            let last = Duration::from_millis(self.last_item_ms.load(Ordering::Acquire));
            self.started.elapsed().saturating_sub(last)
        })
    }
    fn touch(&self) {
        let ms = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX);
        self.last_item_ms.store(ms, Ordering::Release);
    }
}

/// Carried by every request [`serve`] hands the router (an `axum::Extension`): a handler that
/// answers with a long-lived stream calls [`Streaming::claim`] and wraps its stream with
/// [`StreamTicket::track`].
#[derive(Debug, Clone)]
pub struct Streaming {
    conn: Arc<Conn>,
    open: Arc<AtomicUsize>,
    max: usize,
}

impl Streaming {
    /// Exempts this connection from the connection deadline for as long as its stream is read;
    /// `None` when [`ServeLimits::max_streams`] streams are already open.
    pub fn claim(&self) -> Option<StreamTicket> {
        self.open
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.max).then_some(n + 1)
            })
            .ok()?;
        self.conn.touch();
        self.conn.streaming.store(true, Ordering::Release);
        Some(StreamTicket {
            conn: self.conn.clone(),
            open: self.open.clone(),
        })
    }
}

/// A claimed stream; gives its place back when dropped (the client went or the stream ended).
#[derive(Debug)]
pub struct StreamTicket {
    conn: Arc<Conn>,
    open: Arc<AtomicUsize>,
}

impl StreamTicket {
    /// `stream`, noting each item its client takes (a client that stops reading stops taking).
    pub fn track<S: futures_util::Stream + Send + 'static>(
        self,
        stream: S,
    ) -> impl futures_util::Stream<Item = S::Item> + Send + 'static {
        use futures_util::StreamExt;
        stream.map(move |item| {
            self.conn.touch();
            item
        })
    }
}

impl Drop for StreamTicket {
    fn drop(&mut self) {
        self.open.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Serves `router` on `listener` within `limits`, until the task is dropped.
pub async fn serve(listener: TcpListener, router: Router, limits: ServeLimits) {
    let slots = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    let streams = Arc::new(AtomicUsize::new(0));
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
        let conn = Arc::new(Conn {
            started: Instant::now(),
            streaming: AtomicBool::new(false),
            last_item_ms: AtomicU64::new(0),
        });
        let ext = Streaming {
            conn: conn.clone(),
            open: streams.clone(),
            max: limits.max_streams,
        };
        let service = TowerToHyperService::new(router.clone().layer(axum::Extension(ext)));
        tokio::spawn(async move {
            let _slot = slot;
            let http = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout)
                .keep_alive(false)
                .serve_connection(TokioIo::new(stream), service);
            tokio::pin!(http);
            let mut wake = Instant::now() + limits.connection_timeout;
            loop {
                tokio::select! {
                    r = &mut http => {
                        if let Err(e) = r {
                            tracing::debug!(%peer, "admin API connection: {e}");
                        }
                        return;
                    }
                    _ = tokio::time::sleep_until(wake) => {
                        match verdict(&limits, conn.started.elapsed(), conn.idle()) {
                            Verdict::Keep(d) => wake = Instant::now() + d,
                            Verdict::TooSlow => {
                                tracing::debug!(%peer, "admin API connection closed: too slow");
                                return;
                            }
                            Verdict::Stalled => {
                                tracing::debug!(%peer, "admin API stream closed: its client stopped reading");
                                return;
                            }
                        }
                    }
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ServeLimits {
        ServeLimits {
            connection_timeout: Duration::from_secs(15),
            stream_stall: Duration::from_secs(10),
            ..ServeLimits::default()
        }
    }

    #[test]
    fn an_answer_that_is_not_a_stream_is_bound_by_the_connection_deadline() {
        let l = limits();
        let s = Duration::from_secs;
        assert_eq!(verdict(&l, s(4), None), Verdict::Keep(s(11)));
        assert_eq!(verdict(&l, s(15), None), Verdict::TooSlow);
        assert_eq!(verdict(&l, s(3600), None), Verdict::TooSlow);
    }

    #[test]
    fn a_stream_outlives_the_connection_deadline_while_its_client_reads() {
        let l = limits();
        let s = Duration::from_secs;
        assert_eq!(
            verdict(&l, s(3600), Some(Duration::from_millis(100))),
            Verdict::Keep(Duration::from_millis(9900))
        );
        assert_eq!(verdict(&l, s(3600), Some(s(10))), Verdict::Stalled);
        assert_eq!(verdict(&l, s(2), Some(s(11))), Verdict::Stalled);
    }

    #[test]
    fn streams_past_the_cap_are_refused_and_a_dropped_one_frees_its_place() {
        let open = Arc::new(AtomicUsize::new(0));
        let ext = |open: &Arc<AtomicUsize>| Streaming {
            conn: Arc::new(Conn {
                started: Instant::now(),
                streaming: AtomicBool::new(false),
                last_item_ms: AtomicU64::new(0),
            }),
            open: open.clone(),
            max: 2,
        };
        let a = ext(&open);
        assert_eq!(a.conn.idle(), None, "not a stream until claimed");
        let t1 = a.claim().expect("first");
        assert!(a.conn.idle().is_some());
        let _t2 = ext(&open).claim().expect("second");
        assert!(ext(&open).claim().is_none(), "a third is refused");
        drop(t1);
        assert!(ext(&open).claim().is_some(), "its place is free again");
    }
}

//! The socket of a paced UDP link ([`super::Link::open_paced`]), read and written in its
//! owner's turn instead of by a task of its own: one wake-up per tick reads what arrived, runs the
//! owner's step and sends its output, with no hand-over between tasks.

use super::LinkStats;
use crate::frame::{Framer, FramerStats, Received};
use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use tokio::sync::mpsc;

/// Datagrams read in one pace at most (a flood cannot hold the owner).
const PACED_BURST: usize = 4096;

#[derive(Debug)]
pub(super) struct PacedUdp {
    sock: UdpSocket,
    /// The peer: fixed (`udpout`; the socket is connected to it), or learned from the last
    /// datagram that held a frame (`udpin`, as PX4's UDP links answer whoever sent last).
    remote: Option<SocketAddr>,
    learn: bool,
    framer: Framer,
    seen: FramerStats,
    buf: Vec<u8>,
    queue: VecDeque<Received>,
    /// Frames queued through a [`super::LinkSender`], sent at the next pace.
    outbound: mpsc::Receiver<Vec<u8>>,
    stats: Arc<LinkStats>,
}

impl PacedUdp {
    /// Sets the socket non-blocking and, with a fixed peer, connects it: the kernel then keeps
    /// the route instead of looking it up for every datagram, and drops datagrams from others.
    pub(super) fn new(
        sock: UdpSocket,
        remote: Option<SocketAddr>,
        outbound: mpsc::Receiver<Vec<u8>>,
        stats: Arc<LinkStats>,
    ) -> std::io::Result<Self> {
        sock.set_nonblocking(true)?;
        if let Some(to) = remote {
            sock.connect(to)?;
        }
        Ok(Self {
            sock,
            learn: remote.is_none(),
            remote,
            framer: Framer::new(),
            seen: FramerStats::default(),
            buf: vec![0u8; 65536],
            queue: VecDeque::new(),
            outbound,
            stats,
        })
    }

    /// Reads every datagram waiting (up to [`PACED_BURST`]), then sends what senders queued.
    pub(super) fn pace(&mut self) {
        for _ in 0..PACED_BURST {
            match self.sock.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    let frames = self.framer.push_datagram(&self.buf[..n]);
                    if self.learn && !frames.is_empty() {
                        self.remote = Some(from);
                    }
                    self.stats
                        .frames_in
                        .fetch_add(frames.len() as u64, Ordering::Relaxed);
                    self.queue.extend(frames);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP port unreachable from an earlier send (the peer is not up yet); harmless.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => {
                    tracing::warn!("udp receive failed: {e}");
                    break;
                }
            }
        }
        self.stats.absorb(&mut self.seen, self.framer.stats());
        while let Ok(frame) = self.outbound.try_recv() {
            self.send(&frame);
        }
    }

    /// The oldest frame read and not yet handed out.
    pub(super) fn pop(&mut self) -> Option<Received> {
        self.queue.pop_front()
    }

    /// Sends one encoded frame now; counted as a failure with no peer yet or when the kernel
    /// refuses it (a full buffer is not waited for: the next tick sends a newer one).
    pub(super) fn send(&self, frame: &[u8]) {
        let sent = match self.remote {
            Some(_) if !self.learn => Some(self.sock.send(frame)),
            Some(to) => Some(self.sock.send_to(frame, to)),
            None => None,
        };
        let counter = match sent {
            Some(Ok(_)) => &self.stats.frames_out,
            _ => &self.stats.send_failures,
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

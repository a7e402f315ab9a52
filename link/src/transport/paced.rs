//! The socket of a paced UDP link ([`super::Link::open_paced`]), read and written in its
//! owner's turn instead of by a task of its own: one wake-up per tick reads what arrived, runs the
//! owner's step and sends its output, with no hand-over between tasks.
//!
//! Its receive buffer is made as large as the kernel allows, up to [`super::RECEIVE_BUFFER`]:
//! an owner that stalls for a few seconds then finds what PX4 sent meanwhile (about 470
//! datagrams a second on SITL's onboard link, up to 280 bytes each) instead of losing the newest
//! of it. A pinned link
//! ([`super::Pin`]) drops other addresses' datagrams before decoding them.

use super::{LinkStats, Pin};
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
    /// The peer: fixed (`udpout`; the socket is connected to it), learned from the last
    /// datagram that held a frame (`udpin`, as PX4's UDP links answer whoever sent last), or the
    /// pinned autopilot (`udpin` with a [`Pin`]).
    remote: Option<SocketAddr>,
    learn: bool,
    /// On a pinned `udpin` link: the autopilot's address, once known (`remote` follows it).
    pin: Option<Pin>,
    receive_buffer: Option<usize>,
    framer: Framer,
    seen: FramerStats,
    buf: Vec<u8>,
    queue: VecDeque<Received>,
    /// Frames queued through a [`super::LinkSender`], sent at the next pace.
    outbound: mpsc::Receiver<Vec<u8>>,
    stats: Arc<LinkStats>,
}

impl PacedUdp {
    /// Sets the socket non-blocking, sizes its receive buffer and, with a fixed peer, connects
    /// it: the kernel then keeps the route instead of looking it up for every datagram, and drops
    /// datagrams from others. `pin` applies without a fixed peer only.
    pub(super) fn new(
        sock: UdpSocket,
        remote: Option<SocketAddr>,
        pin: Option<Pin>,
        outbound: mpsc::Receiver<Vec<u8>>,
        stats: Arc<LinkStats>,
    ) -> std::io::Result<Self> {
        sock.set_nonblocking(true)?;
        let receive_buffer = super::grow_receive_buffer(&sock, "link");
        if let Some(to) = remote {
            sock.connect(to)?;
        }
        Ok(Self {
            sock,
            learn: remote.is_none(),
            pin: pin.filter(|_| remote.is_none()),
            receive_buffer,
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
                    if self.pin.as_ref().is_some_and(|p| !p.admits(from)) {
                        self.stats.foreign_datagrams.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let frames = self.framer.push_datagram(&self.buf[..n]);
                    if let Some(pin) = &mut self.pin {
                        let was = pin.peer();
                        if !pin.take(from, &frames) {
                            self.stats.foreign_datagrams.fetch_add(1, Ordering::Relaxed);
                            continue;
                        }
                        if was.is_none() {
                            tracing::info!(
                                "autopilot pinned at {from}: other addresses are dropped"
                            );
                        }
                        self.remote = pin.peer();
                    } else if self.learn && !frames.is_empty() {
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

    /// The autopilot's address on a pinned link, once pinned.
    pub(super) fn pinned(&self) -> Option<SocketAddr> {
        self.pin.as_ref().and_then(Pin::peer)
    }

    /// What the kernel reported granting for the receive buffer.
    pub(super) fn receive_buffer(&self) -> Option<usize> {
        self.receive_buffer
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

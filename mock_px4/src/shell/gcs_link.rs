//! A vehicle's GCS link, as PX4 SITL instance i has it: UDP 18570 + i, streaming from boot to the
//! ground station's port (14550, the same for every vehicle: the system id tells them apart), and
//! to every peer that has talked to it lately (PX4's GCS-mode instance answers whoever sends;
//! several ground stations may watch one vehicle).

use crate::MockError;
use laei_link::frame::{Encoder, Framer};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;

/// A peer keeps getting the streams this long after its last frame.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);
/// At most this many peers per vehicle (the oldest is forgotten first).
const MAX_PEERS: usize = 16;

#[derive(Debug)]
pub(crate) struct GcsLink {
    pub sock: Arc<UdpSocket>,
    /// Where it streams from boot (`None`: only to peers).
    pub remote: Option<SocketAddr>,
    /// Peers and when each last sent a frame.
    peers: Vec<(SocketAddr, Duration)>,
    pub framer: Framer,
    pub enc: Encoder,
    pub tx_frames: u64,
}

impl GcsLink {
    pub fn new(sock: Arc<UdpSocket>, remote: Option<SocketAddr>, sysid: u8) -> Self {
        Self {
            sock,
            remote,
            peers: Vec::new(),
            framer: Framer::new(),
            enc: Encoder::new(sysid, 1),
            tx_frames: 0,
        }
    }

    /// `from` sent a frame at `now`.
    pub fn heard(&mut self, from: SocketAddr, now: Duration) {
        if let Some(p) = self.peers.iter_mut().find(|(a, _)| *a == from) {
            p.1 = now;
            return;
        }
        if self.peers.len() >= MAX_PEERS {
            self.peers.sort_by_key(|&(_, at)| at);
            self.peers.remove(0);
        }
        tracing::info!(%from, "GCS peer");
        self.peers.push((from, now));
    }

    /// The fixed remote and every peer heard within [`PEER_TIMEOUT`]; forgets older peers.
    pub fn destinations(&mut self, now: Duration) -> Vec<SocketAddr> {
        self.peers
            .retain(|&(_, at)| now.saturating_sub(at) <= PEER_TIMEOUT);
        let mut to: Vec<SocketAddr> = self.remote.into_iter().collect();
        for &(a, _) in &self.peers {
            if !to.contains(&a) {
                to.push(a);
            }
        }
        to
    }

    pub fn send(&mut self, bytes: &[u8], to: &[SocketAddr]) {
        for dest in to {
            if let Err(e) = self.sock.try_send_to(bytes, *dest) {
                tracing::trace!("GCS UDP send to {dest}: {e}");
            }
        }
        self.tx_frames += 1;
    }
}

/// Binds `127.0.0.1:port`; a fixed port that is taken falls back to a free one with a warning
/// (a second mock, or PX4 SITL, may hold 18570 + i: the vehicles still fly).
pub(crate) async fn bind(port: u16) -> Result<UdpSocket, MockError> {
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    match UdpSocket::bind(addr).await {
        Ok(s) => Ok(s),
        Err(e) if port != 0 && e.kind() == std::io::ErrorKind::AddrInUse => {
            tracing::warn!("GCS link: UDP {addr} is in use, using a free port instead");
            UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))
                .await
                .map_err(|source| MockError::Io {
                    what: "bind GCS UDP 127.0.0.1:0".into(),
                    source,
                })
        }
        Err(source) => Err(MockError::Io {
            what: format!("bind GCS UDP {addr}"),
            source,
        }),
    }
}

/// `HOST:PORT` of the ground station; `none`, empty or port 0: no fixed remote.
pub(crate) fn parse_remote(s: &str) -> Result<Option<(String, u16)>, MockError> {
    let s = s.trim();
    if s.is_empty() || s.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    let (host, port) = s
        .rsplit_once(':')
        .ok_or_else(|| MockError::Invalid(format!("gcs_remote {s:?}: expected HOST:PORT")))?;
    let port: u16 = port
        .parse()
        .map_err(|_| MockError::Invalid(format!("gcs_remote {s:?}: bad port")))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(MockError::Invalid(format!("gcs_remote {s:?}: no host")));
    }
    Ok((port != 0).then(|| (host.to_string(), port)))
}

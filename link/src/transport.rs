//! The tokio shell of a MAVLink link: one task owns the socket, serial port or TCP stream; frames
//! come out of a channel and encoded frames go in. UDP peers are re-learned from each datagram,
//! TCP and serial links reopen after an error, so a lost link recovers without a restart. A paced
//! UDP link ([`Link::open_paced`], the bridge's) has no task: its owner reads and writes the
//! socket in its own turn (`paced`). A paced `udpin` link can also be pinned to the autopilot
//! ([`Link::open_paced_pinned`], [`Pin`]): the first address that sends one of the autopilot's
//! frames is the only one heard or answered from then on.

use crate::LinkError;
use crate::conn::ConnectionSpec;
use crate::frame::{Framer, FramerStats, Received};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

mod paced;

/// The receive buffer [`grow_receive_buffer`] asks for (bytes). Linux grants at most
/// `net.core.rmem_max`.
pub const RECEIVE_BUFFER: usize = 4 << 20;

/// Asks for a receive buffer of [`RECEIVE_BUFFER`] on a UDP socket (`what`, for the log), halving on refusal (some kernels
/// refuse instead of capping) down to 64 KiB, and returns what the kernel reports it granted. A
/// socket that many peers send to (a mothership's, a bridge's or a relay's swarm socket at 50 UAVs:
/// a launch alone is three datagrams per UAV, on top of every UAV's state at 10 Hz) otherwise
/// drops a burst whole while its owner waits for a core, at the default of about 200 KB.
pub fn grow_receive_buffer<S: std::os::fd::AsFd>(sock: &S, what: &str) -> Option<usize> {
    let s = socket2::SockRef::from(sock);
    let mut ask = RECEIVE_BUFFER;
    while ask >= 64 << 10 && s.set_recv_buffer_size(ask).is_err() {
        ask /= 2;
    }
    match s.recv_buffer_size() {
        Ok(granted) => {
            tracing::info!(
                "{what} udp receive buffer: asked {ask} bytes, the kernel granted {granted} \
                 (Linux caps it at net.core.rmem_max and reports it doubled)"
            );
            Some(granted)
        }
        Err(e) => {
            tracing::warn!("{what} udp receive buffer unknown: {e}");
            None
        }
    }
}

const CHANNEL: usize = 1024;
const REOPEN_DELAY: Duration = Duration::from_millis(500);

/// Counters of one link, readable while it runs.
#[derive(Debug, Default)]
pub struct LinkStats {
    pub frames_in: AtomicU64,
    pub frames_out: AtomicU64,
    pub garbage_bytes: AtomicU64,
    /// Frames dropped by the decoder: bad CRC, unknown id, undecodable, truncated.
    pub bad_frames: AtomicU64,
    /// Outgoing frames that could not be sent (no peer yet, link down, queue full).
    pub send_failures: AtomicU64,
    pub reconnects: AtomicU64,
    /// Datagrams a pinned link dropped ([`Pin`]): from another address than the autopilot's, or,
    /// before it was pinned, with no frame of the autopilot in them.
    pub foreign_datagrams: AtomicU64,
}

impl LinkStats {
    fn absorb(&self, before: &mut FramerStats, now: FramerStats) {
        self.garbage_bytes
            .fetch_add(now.garbage_bytes - before.garbage_bytes, Ordering::Relaxed);
        self.bad_frames
            .fetch_add(now.dropped() - before.dropped(), Ordering::Relaxed);
        *before = now;
    }

    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
}

/// The MAVLink address of an autopilot: the system and component id its frames carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AutopilotId {
    pub system_id: u8,
    pub component_id: u8,
}

impl AutopilotId {
    /// PX4's autopilot as the bridge's fleet files have it: system 1, component 1
    /// (`MAV_COMP_ID_AUTOPILOT1`).
    pub const PX4: AutopilotId = AutopilotId {
        system_id: 1,
        component_id: 1,
    };
}

/// Sans-IO: which datagrams a `udpin` link pinned to its autopilot takes. Until pinned, a
/// datagram that holds a frame from the autopilot's system and component id pins its source
/// address, and any other datagram is foreign; once pinned, a datagram from another address is
/// foreign before it is even decoded. Foreign datagrams are dropped (and counted by the link).
/// The pin holds for the life of the link: whoever sends the autopilot's ids first owns it, so a
/// vehicle's bridge starts listening before anyone else can reach its port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pin {
    autopilot: AutopilotId,
    peer: Option<SocketAddr>,
}

impl Pin {
    pub fn new(autopilot: AutopilotId) -> Self {
        Self {
            autopilot,
            peer: None,
        }
    }

    /// The autopilot's address, once pinned.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Whether a datagram from `from` is worth decoding: anything before pinning, the pinned
    /// address's only after.
    pub fn admits(&self, from: SocketAddr) -> bool {
        self.peer.is_none_or(|p| p == from)
    }

    /// Whether the decoded frames of a datagram from `from` are taken; pins `from` when they are
    /// the first to hold one of the autopilot's.
    pub fn take(&mut self, from: SocketAddr, frames: &[Received]) -> bool {
        match self.peer {
            Some(p) => p == from,
            None => {
                let ours = frames.iter().any(|f| {
                    f.header.system_id == u32::from(self.autopilot.system_id)
                        && f.header.component_id == self.autopilot.component_id
                });
                if ours {
                    self.peer = Some(from);
                }
                ours
            }
        }
    }
}

/// Sends encoded frames on a link; cheap to clone.
#[derive(Debug, Clone)]
pub struct LinkSender {
    tx: mpsc::Sender<Vec<u8>>,
    stats: Arc<LinkStats>,
}

impl LinkSender {
    /// Queues one encoded frame; never blocks (a full queue drops and counts the frame).
    pub fn send(&self, frame: Vec<u8>) {
        if self.tx.try_send(frame).is_err() {
            self.stats.send_failures.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// An open MAVLink link.
#[derive(Debug)]
pub struct Link {
    rx: mpsc::Receiver<Received>,
    sender: LinkSender,
    stats: Arc<LinkStats>,
    local_addr: Option<SocketAddr>,
    /// The task that owns the socket, port or stream; `None` on a paced UDP link.
    task: Option<JoinHandle<()>>,
    /// A paced UDP link: its owner reads and writes the socket itself.
    paced: Option<paced::PacedUdp>,
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(t) = &self.task {
            t.abort();
        }
    }
}

impl Link {
    /// Opens the link a connection string describes.
    pub async fn open(spec: &ConnectionSpec) -> Result<Link, LinkError> {
        let open_err = |source| LinkError::Open {
            spec: spec.to_string(),
            source,
        };
        match spec {
            ConnectionSpec::UdpIn(_) | ConnectionSpec::UdpOut(_) => {
                let (sock, remote) = bind_udp(spec)
                    .await?
                    .ok_or_else(|| open_err(std::io::Error::other("not a UDP link")))?;
                Ok(Self::from_udp(sock, remote))
            }
            ConnectionSpec::TcpIn(addr) => {
                let listener = TcpListener::bind(addr).await.map_err(open_err)?;
                let local = listener.local_addr().ok();
                Ok(Self::spawn(local, move |io| tcp_in(listener, io)))
            }
            ConnectionSpec::TcpOut(addr) => {
                let addr = addr.clone();
                Ok(Self::spawn(None, move |io| tcp_out(addr, io)))
            }
            ConnectionSpec::Serial { path, baud } => {
                // Open once here so a wrong path is a clear start-up error; reopen in the task.
                let port = open_serial(path, *baud)?;
                let (path, baud) = (path.clone(), *baud);
                Ok(Self::spawn(None, move |io| serial(path, baud, port, io)))
            }
        }
    }

    /// A link on an already bound UDP socket (tests bind port 0 and pass the socket in). With
    /// `remote` unset the link answers whoever sent last, as PX4's UDP links do.
    pub fn from_udp(sock: UdpSocket, remote: Option<SocketAddr>) -> Link {
        let local = sock.local_addr().ok();
        Self::spawn(local, move |io| udp(sock, remote, io))
    }

    /// Like [`Link::open`], except that a UDP link reads its socket only when [`Link::pace`] is
    /// called: what PX4 sends waits in the kernel's buffer until the owner's next tick and is read
    /// in one go then, instead of waking the process for each burst (PX4 streams ATTITUDE at 100 Hz,
    /// positions at 30–50 Hz, each at its own instant). A frame is then up to one tick older when
    /// it is handled. The link has no task: `pace` reads and [`Link::send`] writes the socket in
    /// the caller's turn, so sends are not delayed either. A `udpout` link's socket is connected
    /// to its peer. The socket's receive buffer is made as large as the kernel allows, up to
    /// 4 MiB ([`Link::receive_buffer`]). TCP and serial links are opened as by `open`.
    pub async fn open_paced(spec: &ConnectionSpec) -> Result<Link, LinkError> {
        Self::paced(spec, None).await
    }

    /// [`Link::open_paced`], and on a `udpin` link pinned to `autopilot` ([`Pin`]): the first
    /// address that sends a frame from its system and component id is the only one whose
    /// datagrams are read (the others are dropped and counted in
    /// [`LinkStats::foreign_datagrams`]) and the only one sent to; until then nothing is sent.
    /// A `udpout` link's socket is connected to its peer already, and TCP and serial links are
    /// point to point: those are opened as by `open_paced`.
    pub async fn open_paced_pinned(
        spec: &ConnectionSpec,
        autopilot: AutopilotId,
    ) -> Result<Link, LinkError> {
        Self::paced(spec, Some(Pin::new(autopilot))).await
    }

    async fn paced(spec: &ConnectionSpec, pin: Option<Pin>) -> Result<Link, LinkError> {
        let Some((sock, remote)) = bind_udp(spec).await? else {
            return Self::open(spec).await;
        };
        let open_err = |source| LinkError::Open {
            spec: spec.to_string(),
            source,
        };
        let local = sock.local_addr().ok();
        // Out of tokio's reactor: a socket registered there wakes the thread for every datagram
        // even when no task waits on it.
        let sock = sock.into_std().map_err(open_err)?;
        let (tx, out_rx) = mpsc::channel(CHANNEL);
        let (_, rx) = mpsc::channel(1);
        let stats = Arc::new(LinkStats::default());
        let paced =
            paced::PacedUdp::new(sock, remote, pin, out_rx, stats.clone()).map_err(open_err)?;
        Ok(Link {
            rx,
            sender: LinkSender {
                tx,
                stats: stats.clone(),
            },
            stats,
            local_addr: local,
            task: None,
            paced: Some(paced),
        })
    }

    /// On a paced link, reads everything that has arrived (and sends what was queued through a
    /// [`LinkSender`]); [`Link::try_recv`] then hands it out. On any other link, nothing.
    pub fn pace(&mut self) {
        if let Some(p) = &mut self.paced {
            p.pace();
        }
    }

    fn spawn<F, Fut>(local_addr: Option<SocketAddr>, run: F) -> Link
    where
        F: FnOnce(TaskIo) -> Fut,
        Fut: std::future::Future<Output = ()> + Send + 'static,
    {
        let (in_tx, rx) = mpsc::channel(CHANNEL);
        let (tx, out_rx) = mpsc::channel(CHANNEL);
        let stats = Arc::new(LinkStats::default());
        let io = TaskIo {
            inbound: in_tx,
            outbound: out_rx,
            stats: stats.clone(),
        };
        let task = tokio::spawn(run(io));
        Link {
            rx,
            sender: LinkSender {
                tx,
                stats: stats.clone(),
            },
            stats,
            local_addr,
            task: Some(task),
            paced: None,
        }
    }

    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    /// On a pinned link ([`Link::open_paced_pinned`]), the autopilot's address once pinned.
    pub fn autopilot(&self) -> Option<SocketAddr> {
        self.paced.as_ref().and_then(|p| p.pinned())
    }

    /// On a paced UDP link, the receive buffer the kernel granted (`SO_RCVBUF` as read back; Linux
    /// reports twice what was asked, its bookkeeping included).
    pub fn receive_buffer(&self) -> Option<usize> {
        self.paced.as_ref().and_then(|p| p.receive_buffer())
    }

    /// The next decoded frame; `None` once the link task has ended. On a paced link, a frame
    /// read by the last [`Link::pace`], and otherwise never (only `pace` reads).
    pub async fn recv(&mut self) -> Option<Received> {
        if let Some(p) = &mut self.paced {
            return match p.pop() {
                Some(f) => Some(f),
                None => std::future::pending().await,
            };
        }
        self.rx.recv().await
    }

    /// A frame already received, if any, without waiting.
    pub fn try_recv(&mut self) -> Option<Received> {
        if let Some(p) = &mut self.paced {
            return p.pop();
        }
        self.rx.try_recv().ok()
    }

    pub fn sender(&self) -> LinkSender {
        self.sender.clone()
    }

    /// Sends one encoded frame: at once on a paced link, through the link's task otherwise.
    pub fn send(&self, frame: Vec<u8>) {
        match &self.paced {
            Some(p) => p.send(&frame),
            None => self.sender.send(frame),
        }
    }

    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }
}

struct TaskIo {
    inbound: mpsc::Sender<Received>,
    outbound: mpsc::Receiver<Vec<u8>>,
    stats: Arc<LinkStats>,
}

impl TaskIo {
    /// Hands decoded frames to the reader; false once the reader is gone.
    fn deliver(&self, frames: Vec<Received>, framer: &Framer, seen: &mut FramerStats) -> bool {
        self.stats.absorb(seen, framer.stats());
        for f in frames {
            self.stats.frames_in.fetch_add(1, Ordering::Relaxed);
            if let Err(mpsc::error::TrySendError::Closed(_)) = self.inbound.try_send(f) {
                return false;
            }
        }
        true
    }
}

/// The socket and the fixed peer of a UDP connection string; `None` for other kinds.
async fn bind_udp(
    spec: &ConnectionSpec,
) -> Result<Option<(UdpSocket, Option<SocketAddr>)>, LinkError> {
    let open_err = |source| LinkError::Open {
        spec: spec.to_string(),
        source,
    };
    match spec {
        ConnectionSpec::UdpIn(addr) => {
            let sock = UdpSocket::bind(addr).await.map_err(open_err)?;
            Ok(Some((sock, None)))
        }
        ConnectionSpec::UdpOut(addr) => {
            let remote = tokio::net::lookup_host(addr)
                .await
                .map_err(open_err)?
                .next()
                .ok_or_else(|| open_err(std::io::Error::other("address did not resolve")))?;
            let bind: SocketAddr = if remote.is_ipv4() {
                ([0, 0, 0, 0], 0).into()
            } else {
                ([0u16; 8], 0).into()
            };
            let sock = UdpSocket::bind(bind).await.map_err(open_err)?;
            Ok(Some((sock, Some(remote))))
        }
        _ => Ok(None),
    }
}

/// The receiving side of a UDP link: the frames of each datagram, and the peer learned from the
/// last datagram that held one (when no fixed peer was given).
struct UdpReceiver {
    learn: bool,
    framer: Framer,
    seen: FramerStats,
}

impl UdpReceiver {
    fn new(remote: &Option<SocketAddr>) -> Self {
        Self {
            learn: remote.is_none(),
            framer: Framer::new(),
            seen: FramerStats::default(),
        }
    }

    /// Decodes one datagram and hands its frames on; false once the reader is gone.
    fn datagram(
        &mut self,
        bytes: &[u8],
        from: SocketAddr,
        remote: &mut Option<SocketAddr>,
        io: &TaskIo,
    ) -> bool {
        let frames = self.framer.push_datagram(bytes);
        if self.learn && !frames.is_empty() {
            *remote = Some(from);
        }
        io.deliver(frames, &self.framer, &mut self.seen)
    }
}

async fn udp(sock: UdpSocket, mut remote: Option<SocketAddr>, mut io: TaskIo) {
    let mut rx = UdpReceiver::new(&remote);
    let mut buf = vec![0u8; 65536];
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    // Then whatever else is already queued, without another trip through the
                    // reactor: PX4 sends its streams in bursts.
                    let mut next = Some((n, from));
                    while let Some((n, from)) = next {
                        if !rx.datagram(&buf[..n], from, &mut remote, &io) {
                            return;
                        }
                        next = sock.try_recv_from(&mut buf).ok();
                    }
                }
                // ICMP port unreachable from an earlier send shows up here on Linux; harmless.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => {
                    tracing::warn!("udp receive failed: {e}");
                    tokio::time::sleep(REOPEN_DELAY).await;
                }
            },
            frame = io.outbound.recv() => {
                let Some(frame) = frame else { return };
                match remote {
                    Some(to) => match sock.send_to(&frame, to).await {
                        Ok(_) => { io.stats.frames_out.fetch_add(1, Ordering::Relaxed); }
                        Err(_) => { io.stats.send_failures.fetch_add(1, Ordering::Relaxed); }
                    },
                    None => { io.stats.send_failures.fetch_add(1, Ordering::Relaxed); }
                }
            }
        }
    }
}

/// Serves one byte stream until it fails or the reader goes away; returns false in the latter case.
async fn serve_stream<S: AsyncRead + AsyncWrite + Unpin>(stream: S, io: &mut TaskIo) -> bool {
    let (mut rd, mut wr) = tokio::io::split(stream);
    let mut framer = Framer::new();
    let mut seen = FramerStats::default();
    let mut buf = vec![0u8; 4096];
    loop {
        tokio::select! {
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => return true,
                Ok(n) => {
                    let frames = framer.push(&buf[..n]);
                    if !io.deliver(frames, &framer, &mut seen) {
                        return false;
                    }
                }
            },
            frame = io.outbound.recv() => {
                let Some(frame) = frame else { return false };
                if wr.write_all(&frame).await.is_err() {
                    io.stats.send_failures.fetch_add(1, Ordering::Relaxed);
                    return true;
                }
                io.stats.frames_out.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Drops what is queued while there is no peer to send it to.
fn drain_unsendable(io: &mut TaskIo) {
    while io.outbound.try_recv().is_ok() {
        io.stats.send_failures.fetch_add(1, Ordering::Relaxed);
    }
}

async fn tcp_in(listener: TcpListener, mut io: TaskIo) {
    loop {
        drain_unsendable(&mut io);
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = tokio::time::sleep(REOPEN_DELAY) => continue,
        };
        match accepted {
            Ok((stream, peer)) => {
                tracing::info!("tcp client {peer} connected");
                let _ = stream.set_nodelay(true);
                if !serve_stream(stream, &mut io).await {
                    return;
                }
                io.stats.reconnects.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("tcp client {peer} went away");
            }
            Err(e) => {
                tracing::warn!("tcp accept failed: {e}");
                tokio::time::sleep(REOPEN_DELAY).await;
            }
        }
    }
}

async fn tcp_out(addr: String, mut io: TaskIo) {
    loop {
        drain_unsendable(&mut io);
        match TcpStream::connect(&addr).await {
            Ok(stream) => {
                let _ = stream.set_nodelay(true);
                if !serve_stream(stream, &mut io).await {
                    return;
                }
                tracing::warn!("tcp link to {addr} lost; reconnecting");
            }
            Err(e) => tracing::debug!("tcp connect to {addr}: {e}"),
        }
        io.stats.reconnects.fetch_add(1, Ordering::Relaxed);
        tokio::time::sleep(REOPEN_DELAY).await;
    }
}

fn open_serial(path: &str, baud: u32) -> Result<tokio_serial::SerialStream, LinkError> {
    use tokio_serial::SerialPortBuilderExt;
    tokio_serial::new(path, baud)
        .open_native_async()
        .map_err(|source| LinkError::Serial {
            path: path.to_string(),
            baud,
            source,
        })
}

async fn serial(path: String, baud: u32, first: tokio_serial::SerialStream, mut io: TaskIo) {
    let mut port = Some(first);
    loop {
        if let Some(p) = port.take() {
            if !serve_stream(p, &mut io).await {
                return;
            }
            tracing::warn!("serial port {path} failed; reopening");
        }
        drain_unsendable(&mut io);
        tokio::time::sleep(REOPEN_DELAY).await;
        io.stats.reconnects.fetch_add(1, Ordering::Relaxed);
        port = open_serial(&path, baud).ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Encoder;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    fn frames(sys: u8, comp: u8) -> Vec<Received> {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        Framer::new().push_datagram(&Encoder::new(sys, comp).encode(&hb))
    }

    #[test]
    fn the_first_address_with_the_autopilots_ids_is_pinned_for_good() {
        let (px4, rogue): (SocketAddr, SocketAddr) = (
            "127.0.0.1:14580".parse().expect("addr"),
            "127.0.0.1:9999".parse().expect("addr"),
        );
        let mut pin = Pin::new(AutopilotId::PX4);
        assert!(pin.admits(rogue));
        assert!(!pin.take(rogue, &frames(66, 1)), "another system");
        assert!(!pin.take(rogue, &frames(1, 190)), "another component");
        assert!(!pin.take(rogue, &[]), "garbage");
        assert_eq!(pin.peer(), None);
        assert!(pin.take(px4, &frames(1, 1)));
        assert_eq!(pin.peer(), Some(px4));
        // From now on only PX4's address, whatever the frames say.
        assert!(!pin.admits(rogue));
        assert!(!pin.take(rogue, &frames(1, 1)));
        assert!(pin.admits(px4) && pin.take(px4, &frames(1, 100)));
        assert_eq!(pin.peer(), Some(px4));
    }
}

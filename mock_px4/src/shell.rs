//! The tokio shell: two UDP sockets per vehicle (like PX4 SITL instance i: the onboard link and
//! the GCS link, [`gcs_link`]), one timer loop that
//! steps the [`World`] on the real monotonic clock and emits the streams, fault injection, `.tlog`
//! recording, and a newline-delimited JSON control socket.

use crate::MockError;
use crate::control::{self, Effect, LinkCounters, LinkFaults};
use crate::vehicle::{Link, VehicleParams};
use crate::world::{World, WorldReport};
use gcs_link::GcsLink;
use laei_link::frame::{Encoder, Framer};
use laei_link::tlog::TlogWriter;
use mavlink::dialects::common::MavMessage;
use options::check_options;
pub use options::{Faults, MockOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior};

/// Where everything is, sent once all sockets are bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ready {
    pub vehicles: Vec<ReadyVehicle>,
    pub control: SocketAddr,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReadyVehicle {
    pub id: u32,
    pub sysid: u8,
    pub listen: SocketAddr,
    /// Where it streams from boot (port 0: nowhere until a client talks).
    pub remote: SocketAddr,
    /// Its GCS link's UDP port (PX4 SITL: 18570 + i).
    pub gcs: SocketAddr,
    /// Where the GCS link streams from boot (PX4 SITL: 127.0.0.1:14550; `None`: only to peers).
    pub gcs_remote: Option<SocketAddr>,
}

/// One vehicle's side of the wire.
#[derive(Debug)]
pub(crate) struct VLink {
    sock: Arc<UdpSocket>,
    remote: Option<SocketAddr>,
    peer: Option<SocketAddr>,
    framer: Framer,
    enc: Encoder,
    tlog: Option<TlogWriter>,
    pub tx_frames: u64,
    pub lost: u64,
}

impl VLink {
    pub fn rx_stats(&self) -> laei_link::FramerStats {
        self.framer.stats()
    }
}

#[derive(Debug)]
struct Datagram {
    at: Duration,
    index: usize,
    link: Link,
    bytes: Vec<u8>,
    from: SocketAddr,
}

#[derive(Debug)]
struct Outgoing {
    at: Duration,
    index: usize,
    bytes: Vec<u8>,
    to: Vec<SocketAddr>,
}

/// A control request: the line, and where the response goes. For `shutdown` the connection
/// confirms on the second channel once the response is written.
#[derive(Debug)]
pub(crate) struct ControlReq {
    line: String,
    reply: oneshot::Sender<(String, Option<oneshot::Sender<()>>)>,
}

/// Aborts the helper tasks when `run` ends or is dropped.
struct Tasks(Vec<JoinHandle<()>>);

impl Drop for Tasks {
    fn drop(&mut self) {
        for t in &self.0 {
            t.abort();
        }
    }
}

/// The mutable state of the main loop (what the control socket inspects and changes).
#[derive(Debug)]
pub(crate) struct Shell {
    pub world: World,
    pub links: Vec<VLink>,
    pub(crate) gcs: Vec<GcsLink>,
    pub faults: LinkFaults,
    rng: ChaCha8Rng,
    inbound: VecDeque<Datagram>,
    outbound: VecDeque<Outgoing>,
    start: Instant,
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> MockError {
    let what = what.into();
    move |source| MockError::Io { what, source }
}

async fn resolve(host: &str) -> Result<IpAddr, MockError> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(ip);
    }
    let mut addrs = tokio::net::lookup_host((host, 0))
        .await
        .map_err(io_err(format!("resolve {host}")))?;
    addrs
        .next()
        .map(|a| a.ip())
        .ok_or_else(|| MockError::Invalid(format!("{host} has no address")))
}

/// Runs the mock until a `shutdown` request or `opts.duration`; returns the ground truth.
pub async fn run(
    opts: MockOptions,
    ready: oneshot::Sender<Ready>,
) -> Result<WorldReport, MockError> {
    run_until(opts, ready, std::future::pending()).await
}

/// [`run`], ending also when `stop` completes (Ctrl-C, SIGTERM), with the same ground truth.
pub async fn run_until(
    opts: MockOptions,
    ready: oneshot::Sender<Ready>,
    stop: impl std::future::Future<Output = ()>,
) -> Result<WorldReport, MockError> {
    let mut stop = std::pin::pin!(stop);
    check_options(&opts)?;
    opts.fleet.validate()?;
    let params = vehicle_params(&opts);
    let world = World::from_fleet(&opts.fleet, &params)?;
    let remote_ip = resolve(&opts.remote_host).await?;
    let gcs_remote = match gcs_link::parse_remote(&opts.gcs_remote)? {
        Some((host, port)) => Some(SocketAddr::new(resolve(&host).await?, port)),
        None => None,
    };
    let (in_tx, mut in_rx) = mpsc::channel::<Datagram>(4096);
    let mut tasks = Tasks(Vec::new());
    let start = Instant::now();
    let wiring = Wiring {
        opts: &opts,
        remote_ip,
        gcs_remote,
        in_tx: &in_tx,
        start,
    };
    let vehicles = wiring.bind_vehicles(&mut tasks).await?;
    let (control_addr, mut ctl_rx) = start_control(&opts.control, &mut tasks).await?;
    let _ = ready.send(Ready {
        vehicles: vehicles.ready,
        control: control_addr,
    });

    let mut shell = Shell::new(world, vehicles.links, vehicles.gcs, &opts.faults, start);
    let mut kills = kill_schedule(&opts.faults);
    let period = Duration::from_secs_f64(1.0 / opts.physics_hz);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = &mut stop => break,
            _ = tick.tick() => {
                let now = start.elapsed();
                shell.tick(now, period, &mut kills);
                if opts.duration.is_some_and(|d| now >= d) {
                    break;
                }
            }
            Some(d) = in_rx.recv() => shell.arrive(d),
            Some(req) = ctl_rx.recv() => {
                if shell.control(req).await == Effect::Shutdown {
                    break;
                }
            }
        }
    }
    shell.finish(tasks)
}

/// The vehicle parameters, with the battery drain and pre-arm time the options override.
fn vehicle_params(opts: &MockOptions) -> VehicleParams {
    let mut params = VehicleParams::default();
    if let Some(d) = opts.faults.battery_drain_per_s {
        params.battery_drain_per_s = d;
    }
    if let Some(p) = opts.prearm_s {
        params.prearm_s = p;
    }
    params
}

/// Port `base + i` for vehicle `i` (`base` 0: let the system pick, for every vehicle).
fn vehicle_port(base: u16, i: usize) -> Result<u16, MockError> {
    if base == 0 {
        Ok(0)
    } else {
        u16::try_from(i)
            .ok()
            .and_then(|i| base.checked_add(i))
            .ok_or_else(|| MockError::Invalid(format!("port {base} + {i} overflows")))
    }
}

/// What binding the vehicles' sockets needs: the options, resolved remotes, the inbound channel
/// and the clock its datagrams are stamped with.
struct Wiring<'a> {
    opts: &'a MockOptions,
    remote_ip: IpAddr,
    gcs_remote: Option<SocketAddr>,
    in_tx: &'a mpsc::Sender<Datagram>,
    start: Instant,
}

/// Every vehicle's links, in fleet order, and where they are.
struct BoundVehicles {
    links: Vec<VLink>,
    gcs: Vec<GcsLink>,
    ready: Vec<ReadyVehicle>,
}

impl Wiring<'_> {
    /// Binds every vehicle's two sockets, in fleet order, with a reader task on each.
    async fn bind_vehicles(&self, tasks: &mut Tasks) -> Result<BoundVehicles, MockError> {
        let mut bound = BoundVehicles {
            links: Vec::new(),
            gcs: Vec::new(),
            ready: Vec::new(),
        };
        for (i, uav) in self.opts.fleet.uavs.iter().enumerate() {
            self.bind_vehicle(i, uav, tasks, &mut bound).await?;
        }
        Ok(bound)
    }

    /// Vehicle `i`'s onboard socket (and `.tlog`), then its GCS socket, each with a reader task.
    async fn bind_vehicle(
        &self,
        i: usize,
        uav: &laei_config::Uav,
        tasks: &mut Tasks,
        bound: &mut BoundVehicles,
    ) -> Result<(), MockError> {
        let opts = self.opts;
        let listen = SocketAddr::from(([127, 0, 0, 1], vehicle_port(opts.listen_base, i)?));
        let sock = Arc::new(
            UdpSocket::bind(listen)
                .await
                .map_err(io_err(format!("bind UDP {listen}")))?,
        );
        let local = sock.local_addr().map_err(io_err("local address"))?;
        let remote_port = vehicle_port(opts.remote_base, i)?;
        let remote = SocketAddr::new(self.remote_ip, remote_port);
        let tlog = match &opts.tlog_dir {
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .map_err(io_err(format!("create {}", dir.display())))?;
                Some(TlogWriter::create(
                    &dir.join(format!("vehicle-{}.tlog", uav.id)),
                )?)
            }
            None => None,
        };
        tasks.0.push(tokio::spawn(reader(
            i,
            Link::Onboard,
            Arc::clone(&sock),
            self.in_tx.clone(),
            self.start,
        )));
        let gsock = Arc::new(gcs_link::bind(vehicle_port(opts.gcs_listen_base, i)?).await?);
        let gcs_local = gsock.local_addr().map_err(io_err("GCS local address"))?;
        tasks.0.push(tokio::spawn(reader(
            i,
            Link::Gcs,
            Arc::clone(&gsock),
            self.in_tx.clone(),
            self.start,
        )));
        bound
            .gcs
            .push(GcsLink::new(gsock, self.gcs_remote, uav.sysid()));
        bound.links.push(VLink {
            sock,
            remote: (remote_port != 0).then_some(remote),
            peer: None,
            framer: Framer::new(),
            enc: Encoder::new(uav.sysid(), 1),
            tlog,
            tx_frames: 0,
            lost: 0,
        });
        bound.ready.push(ReadyVehicle {
            id: uav.id,
            sysid: uav.sysid(),
            listen: local,
            remote,
            gcs: gcs_local,
            gcs_remote: self.gcs_remote,
        });
        Ok(())
    }
}

/// Binds the control socket and starts accepting on it: its address and the request channel.
async fn start_control(
    addr: &str,
    tasks: &mut Tasks,
) -> Result<(SocketAddr, mpsc::Receiver<ControlReq>), MockError> {
    let listener = TcpListener::bind(addr)
        .await
        .map_err(io_err(format!("bind control {addr}")))?;
    let control_addr = listener.local_addr().map_err(io_err("control address"))?;
    let (ctl_tx, ctl_rx) = mpsc::channel::<ControlReq>(64);
    tasks.0.push(tokio::spawn(accept_control(listener, ctl_tx)));
    Ok((control_addr, ctl_rx))
}

/// The scheduled kills: vehicle index and the time it dies.
fn kill_schedule(f: &Faults) -> Vec<(usize, Duration)> {
    f.kill
        .iter()
        .map(|&(i, at)| (i, Duration::from_secs_f64(at)))
        .collect()
}

async fn reader(
    index: usize,
    link: Link,
    sock: Arc<UdpSocket>,
    tx: mpsc::Sender<Datagram>,
    start: Instant,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        match sock.recv_from(&mut buf).await {
            Ok((n, from)) => {
                let d = Datagram {
                    at: start.elapsed(),
                    index,
                    link,
                    bytes: buf[..n].to_vec(),
                    from,
                };
                if tx.send(d).await.is_err() {
                    return;
                }
            }
            Err(e) => {
                // ICMP errors surface here on some platforms; the socket stays usable.
                tracing::debug!(index, "UDP receive: {e}");
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
        }
    }
}

async fn accept_control(listener: TcpListener, tx: mpsc::Sender<ControlReq>) {
    loop {
        match listener.accept().await {
            Ok((stream, _)) => {
                tokio::spawn(serve_control(stream, tx.clone()));
            }
            Err(e) => {
                tracing::warn!("control accept: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
}

async fn serve_control(stream: TcpStream, tx: mpsc::Sender<ControlReq>) {
    let (rd, mut wr) = stream.into_split();
    let mut lines = BufReader::new(rd).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        if line.trim().is_empty() {
            continue;
        }
        let (reply, rx) = oneshot::channel();
        if tx.send(ControlReq { line, reply }).await.is_err() {
            return;
        }
        let Ok((response, done)) = rx.await else {
            return;
        };
        let ok = wr.write_all(response.as_bytes()).await.is_ok()
            && wr.write_all(b"\n").await.is_ok()
            && wr.flush().await.is_ok();
        if let Some(done) = done {
            let _ = done.send(());
        }
        if !ok {
            return;
        }
    }
}

impl Shell {
    /// The loop's state at `start`: the bound links, the faults from the options, nothing queued.
    fn new(world: World, links: Vec<VLink>, gcs: Vec<GcsLink>, f: &Faults, start: Instant) -> Self {
        Shell {
            world,
            links,
            gcs,
            faults: LinkFaults {
                cuts: f
                    .cut
                    .iter()
                    .map(|&(i, at, d)| {
                        (
                            i,
                            Duration::from_secs_f64(at),
                            Duration::from_secs_f64(at + d),
                        )
                    })
                    .collect(),
                loss_pct: f.loss_pct,
                latency: Duration::from_secs_f64(f.latency_ms / 1000.0),
            },
            rng: ChaCha8Rng::seed_from_u64(f.seed),
            inbound: VecDeque::new(),
            outbound: VecDeque::new(),
            start,
        }
    }

    /// A timer tick at `now`: the kills that are due, then [`Shell::advance`].
    fn tick(&mut self, now: Duration, period: Duration, kills: &mut Vec<(usize, Duration)>) {
        kills.retain(|&(i, at)| {
            if now >= at {
                self.world.kill(i);
            }
            now < at
        });
        self.advance(now, period);
    }

    /// Answers one control request; for `shutdown`, waits (up to 1 s) until the answer is written.
    async fn control(&mut self, req: ControlReq) -> Effect {
        let now = self.start.elapsed();
        self.world.set_real_elapsed(now);
        let counters: Vec<LinkCounters> = self
            .links
            .iter()
            .map(|l| LinkCounters {
                rx: l.rx_stats(),
                tx_frames: l.tx_frames,
                lost: l.lost,
            })
            .collect();
        let (response, effect) =
            control::handle(&mut self.world, &mut self.faults, &counters, now, &req.line);
        if effect == Effect::Shutdown {
            let (done_tx, done_rx) = oneshot::channel();
            if req.reply.send((response, Some(done_tx))).is_ok() {
                let _ = tokio::time::timeout(Duration::from_secs(1), done_rx).await;
            }
            return effect;
        }
        let _ = req.reply.send((response, None));
        effect
    }

    /// The end of the run: the `.tlog`s flushed, the helper tasks stopped, the ground truth.
    fn finish(mut self, tasks: Tasks) -> Result<WorldReport, MockError> {
        for l in &mut self.links {
            if let Some(t) = &mut l.tlog {
                t.flush()?;
            }
        }
        self.world.set_real_elapsed(self.start.elapsed());
        drop(tasks);
        Ok(self.world.report())
    }

    fn is_cut(&self, index: usize, now: Duration) -> bool {
        self.faults
            .cuts
            .iter()
            .any(|&(i, from, to)| i == index && now >= from && now < to)
    }

    fn lose(&mut self) -> bool {
        self.faults.loss_pct > 0.0 && self.rng.gen_range(0.0..100.0) < self.faults.loss_pct
    }

    pub(crate) fn now(&self) -> Duration {
        self.start.elapsed()
    }

    /// A datagram came off a socket: loss, then (after the latency) delivery. The faults model
    /// the companion's link: the GCS link only goes silent with a killed vehicle.
    fn arrive(&mut self, mut d: Datagram) {
        if d.link == Link::Gcs {
            let now = self.now();
            self.deliver_gcs(now, d);
            return;
        }
        if self.world.is_killed(d.index) || self.is_cut(d.index, d.at) || self.lose() {
            if let Some(l) = self.links.get_mut(d.index) {
                l.lost += 1;
            }
            return;
        }
        if self.faults.latency.is_zero() {
            let now = self.now();
            self.deliver(now, d);
        } else {
            d.at += self.faults.latency;
            self.inbound.push_back(d);
        }
    }

    fn deliver(&mut self, now: Duration, d: Datagram) {
        if self.world.is_killed(d.index) || self.is_cut(d.index, now) {
            return;
        }
        let Some(link) = self.links.get_mut(d.index) else {
            return;
        };
        let frames = link.framer.push_datagram(&d.bytes);
        let mut replies = Vec::new();
        for f in frames {
            link.peer = Some(d.from);
            if let Some(t) = &mut link.tlog
                && let Err(e) = t.write_frame(&f.raw)
            {
                tracing::warn!("tlog: {e}");
            }
            if let Some(v) = self.world.vehicle_mut(d.index) {
                replies.extend(v.handle(now, f.header, &f.msg));
            }
        }
        for m in replies {
            self.transmit(now, d.index, &m);
        }
    }

    fn deliver_gcs(&mut self, now: Duration, d: Datagram) {
        if self.world.is_killed(d.index) {
            return;
        }
        let Some(link) = self.gcs.get_mut(d.index) else {
            return;
        };
        let frames = link.framer.push_datagram(&d.bytes);
        let mut replies = Vec::new();
        for f in frames {
            link.heard(d.from, now);
            if let Some(v) = self.world.vehicle_mut(d.index) {
                replies.extend(v.handle_on(now, Link::Gcs, f.header, &f.msg));
            }
        }
        for m in replies {
            self.transmit_gcs(now, d.index, &m);
        }
    }

    /// Encodes `msg` from vehicle `index` and sends it on its GCS link.
    fn transmit_gcs(&mut self, now: Duration, index: usize, msg: &MavMessage) {
        let Some(link) = self.gcs.get_mut(index) else {
            return;
        };
        let to = link.destinations(now);
        if to.is_empty() {
            return;
        }
        let bytes = link.enc.encode(msg);
        link.send(&bytes, &to);
    }

    /// Encodes `msg` from vehicle `index` and sends it (or queues it behind the latency).
    fn transmit(&mut self, now: Duration, index: usize, msg: &MavMessage) {
        let Some(link) = self.links.get(index) else {
            return;
        };
        let mut to: Vec<SocketAddr> = link.remote.into_iter().collect();
        if let Some(p) = link.peer.filter(|p| Some(*p) != link.remote) {
            to.push(p);
        }
        if to.is_empty() || self.is_cut(index, now) {
            return;
        }
        let lost = self.lose();
        let Some(link) = self.links.get_mut(index) else {
            return;
        };
        let bytes = link.enc.encode(msg);
        if lost {
            link.lost += 1;
            return;
        }
        let out = Outgoing {
            at: now + self.faults.latency,
            index,
            bytes,
            to,
        };
        if self.faults.latency.is_zero() {
            self.send(out);
        } else {
            self.outbound.push_back(out);
        }
    }

    fn send(&mut self, o: Outgoing) {
        let Some(link) = self.links.get_mut(o.index) else {
            return;
        };
        for dest in &o.to {
            if let Err(e) = link.sock.try_send_to(&o.bytes, *dest) {
                tracing::trace!("UDP send to {dest}: {e}");
            }
        }
        link.tx_frames += 1;
        if let Some(t) = &mut link.tlog
            && let Err(e) = t.write_frame(&o.bytes)
        {
            tracing::warn!("tlog: {e}");
        }
    }

    /// One timer tick: delayed arrivals, physics up to `now`, the streams, delayed departures.
    fn advance(&mut self, now: Duration, period: Duration) {
        while self.inbound.front().is_some_and(|d| d.at <= now) {
            if let Some(d) = self.inbound.pop_front() {
                self.deliver(now, d);
            }
        }
        let behind = now.saturating_sub(self.world.time());
        let steps = (behind.as_secs_f64() / period.as_secs_f64())
            .ceil()
            .clamp(1.0, 100.0) as u32;
        let dt = behind / steps;
        let t0 = self.world.time();
        for k in 1..=steps {
            self.world.step(t0 + dt * k, dt);
        }
        for i in 0..self.world.len() {
            if self.world.is_killed(i) {
                continue;
            }
            let msgs = self
                .world
                .vehicle_mut(i)
                .map(|v| v.streams(now))
                .unwrap_or_default();
            for m in &msgs {
                self.transmit(now, i, m);
            }
            let msgs = self
                .world
                .vehicle_mut(i)
                .map(|v| v.streams_on(now, Link::Gcs))
                .unwrap_or_default();
            for m in &msgs {
                self.transmit_gcs(now, i, m);
            }
        }
        while self.outbound.front().is_some_and(|o| o.at <= now) {
            if let Some(o) = self.outbound.pop_front()
                && !self.is_cut(o.index, now)
            {
                self.send(o);
            }
        }
        self.faults.cuts.retain(|&(_, _, to)| to > now);
    }
}

mod gcs_link;
mod options;
#[cfg(test)]
mod tests;

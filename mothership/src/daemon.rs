//! `laei mothership`: the tokio shell around [`Supervisor`]. It owns the swarm socket, the
//! journal, the admin API and the timer; every decision is the core's.

use crate::admin::{self, AdminReply, AdminRequest};
use crate::journal::{Journal, JournalError};
use crate::status::FleetStatus;
use crate::supervisor::{
    Output, Role, Supervisor, SupervisorConfig, SupervisorEvent, SupervisorStats,
};
use laei_proto::dialect as ld;
use laei_proto::{Codec, SUPERVISOR_COMPONENT, SigningKey, signing_timestamp_now};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::{mpsc, oneshot};
use tokio::time::{Instant, MissedTickBehavior};

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("cannot open {what}")]
    Socket {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error("the admin API on {0} is not on loopback: set [mothership] admin_token_file")]
    AdminNeedsToken(SocketAddr),
}

/// How the daemon is wired.
#[derive(Debug)]
pub struct MothershipOptions {
    pub config: SupervisorConfig,
    /// An already bound swarm socket (so tests and the demo can bind port 0).
    pub swarm: std::net::UdpSocket,
    pub endpoints: Vec<SocketAddr>,
    pub key: Option<SigningKey>,
    pub journal: PathBuf,
    /// An already bound admin listener, or none.
    pub admin: Option<std::net::TcpListener>,
    pub admin_token: Option<String>,
    /// Append every event here as a JSON line ([`TimedEvent`]) as it happens, so a killed
    /// supervisor's detections and recoveries are not lost with its summary.
    pub events_log: Option<PathBuf>,
}

/// What the daemon did, returned when it stops.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MothershipSummary {
    pub sysid: u8,
    pub role: Role,
    pub active_at_end: bool,
    pub term: u32,
    pub epoch: u32,
    pub resumed_from_journal: bool,
    pub journal_writes: u64,
    pub stats: SupervisorStats,
    pub events: Vec<TimedEvent>,
    pub swarm_accepted: u64,
    pub swarm_rejected: std::collections::BTreeMap<String, u64>,
    pub swarm_auth_rejected: u64,
    /// How long the rounds, messages and admin requests took (median, p99, max), and each
    /// recovery's compute time.
    pub timing: crate::timing::Timings,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct TimedEvent {
    /// Seconds since the daemon started.
    pub t: f64,
    /// Unix time, to line events up with other processes.
    pub unix_s: f64,
    #[serde(flatten)]
    pub event: SupervisorEvent,
}

const TICK: Duration = Duration::from_millis(20);

/// Runs the supervisor until `stop` resolves.
pub async fn run(
    opts: MothershipOptions,
    stop: impl std::future::Future<Output = ()>,
) -> Result<MothershipSummary, DaemonError> {
    opts.swarm
        .set_nonblocking(true)
        .map_err(sock_err("swarm socket"))?;
    let swarm = UdpSocket::from_std(opts.swarm).map_err(sock_err("swarm socket"))?;
    let _ = swarm.set_broadcast(true);
    let mut journal = Journal::new(&opts.journal);
    let (mut sup, resumed_from_journal) = resume(&mut journal, opts.config)?;
    journal.store(&sup.snapshot())?;
    let fingerprint = opts.key.as_ref().map(SigningKey::fingerprint);
    let mut codec = Codec::new(sup.sysid(), SUPERVISOR_COMPONENT, opts.key)
        .with_clock_window(sup.config().clock_window);
    // Beside the journal: the signed streams' last timestamps, so a restart reopens no replays.
    let mut streams =
        laei_proto::StreamState::open(Some(opts.journal.with_extension("streams")), &mut codec);
    let (tx, mut rx) = mpsc::channel::<(AdminRequest, oneshot::Sender<AdminReply>)>(32);
    if let Some(listener) = opts.admin {
        serve_admin(listener, opts.admin_token.clone(), tx.clone())?;
    }
    tracing::info!(
        sysid = sup.sysid(),
        role = ?sup.role(),
        swarm = ?swarm.local_addr().ok(),
        endpoints = ?opts.endpoints,
        signed = codec.signing(),
        "mothership up ({})",
        if sup.active() { "active" } else { "standby" }
    );
    let events_log = match &opts.events_log {
        Some(p) => Some(EventsLog::open(p)?),
        None => None,
    };
    let mut shell = Shell {
        start: Instant::now(),
        swarm,
        endpoints: opts.endpoints,
        codec,
        fingerprint,
        refusals: laei_proto::RefusalLog::default(),
        echoes: std::collections::VecDeque::new(),
        journal,
        journal_failure: None,
        withheld: 0,
        events_log,
        events: Vec::new(),
        timing: crate::timing::TimingStats::default(),
        live: crate::map::LiveFeed::new(),
    };
    let mut timer = tokio::time::interval(TICK);
    timer.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut buf = vec![0u8; 2048];
    let mut next_gcs_heartbeat = Duration::ZERO;
    let mut last_tick: Option<std::time::Instant> = None;
    tokio::pin!(stop);
    loop {
        let now = shell.start.elapsed();
        let work: Work;
        let began: std::time::Instant;
        let mut pending_reply = None;
        let outputs = tokio::select! {
            _ = &mut stop => break,
            _ = timer.tick() => {
                work = Work::Tick;
                began = std::time::Instant::now();
                if let Some(prev) = last_tick.replace(began) {
                    shell.timing.tick_period.record(began.duration_since(prev));
                }
                let mut o = sup.tick(shell.start.elapsed());
                shell.timing.tick.record(began.elapsed());
                if now >= next_gcs_heartbeat {
                    next_gcs_heartbeat = now + Duration::from_secs(1);
                    o.push(Output::Send(gcs_heartbeat(sup.active())));
                }
                o
            }
            r = shell.swarm.recv_from(&mut buf) => {
                work = Work::Message;
                began = std::time::Instant::now();
                match r {
                    Ok((n, peer)) => shell.on_datagram(&mut sup, buf.get(..n).unwrap_or_default(), peer),
                    Err(_) => Vec::new(),
                }
            }
            Some((req, reply)) = rx.recv() => {
                work = Work::Admin;
                began = std::time::Instant::now();
                let (answer, o) = shell.on_admin(&mut sup, req);
                // Answered only once what it changed is journalled and sent (below).
                pending_reply = Some((reply, answer));
                o
            }
        };
        let compute = began.elapsed();
        let recovery = outputs
            .iter()
            .any(|o| matches!(o, Output::Event(SupervisorEvent::Recovery { .. })));
        streams.maybe_save(&shell.codec);
        let round_journal_failed = shell.deliver(outputs).await;
        if let Some((reply, answer)) = pending_reply {
            let _ = reply.send(shell.answer_after(answer, round_journal_failed));
        }
        // Retry the journal with the current state; guidance resumes once it is written (the
        // supervisor resends what was not acknowledged).
        if shell.journal_failure.is_some() && matches!(work, Work::Tick) {
            shell.retry_journal(&sup).await;
        }
        shell.record_round(work, began.elapsed(), compute, recovery);
        // After the round's timing: the map's status is not the supervisor's work.
        if matches!(work, Work::Tick) && shell.live.status_due(now) {
            let s = shell.status(&sup, now);
            shell.live.status(now, &s);
        }
    }
    streams.save_now(&shell.codec);
    Ok(shell.summary(&sup, resumed_from_journal))
}

/// A socket error naming what could not be opened.
fn sock_err(what: &str) -> impl FnOnce(std::io::Error) -> DaemonError {
    let what = what.to_string();
    move |source| DaemonError::Socket { what, source }
}

/// The supervisor, resumed from the journal when it holds a snapshot (and whether it did).
fn resume(journal: &mut Journal, cfg: SupervisorConfig) -> Result<(Supervisor, bool), DaemonError> {
    Ok(match journal.load()? {
        Some(snap) => {
            tracing::info!(
                "resuming from {}: term {}, epoch {}, failed {:?}",
                journal.path().display(),
                snap.term,
                snap.epoch,
                snap.failed
            );
            (Supervisor::resume(cfg, snap), true)
        }
        None => (Supervisor::new(cfg), false),
    })
}

/// Serves the admin API on `listener` (refused off loopback without a token); its requests
/// come to the loop through `tx`.
fn serve_admin(
    listener: std::net::TcpListener,
    token: Option<String>,
    tx: mpsc::Sender<(AdminRequest, oneshot::Sender<AdminReply>)>,
) -> Result<(), DaemonError> {
    let addr = listener.local_addr().map_err(sock_err("admin listener"))?;
    if !addr.ip().is_loopback() && token.is_none() {
        return Err(DaemonError::AdminNeedsToken(addr));
    }
    listener
        .set_nonblocking(true)
        .map_err(sock_err("admin listener"))?;
    let listener = TcpListener::from_std(listener).map_err(sock_err("admin listener"))?;
    let router = admin::router(tx, token);
    tracing::info!("admin API on http://{addr}");
    tokio::spawn(async move {
        crate::admin_serve::serve(listener, router, crate::admin_serve::ServeLimits::default())
            .await;
    });
    Ok(())
}

/// The daemon's sockets, journal and records around the [`Supervisor`] core.
struct Shell {
    start: Instant,
    swarm: UdpSocket,
    endpoints: Vec<SocketAddr>,
    codec: Codec,
    fingerprint: Option<String>,
    refusals: laei_proto::RefusalLog,
    /// Hashes of the last datagrams sent, to know our own broadcasts when they come back.
    echoes: std::collections::VecDeque<u64>,
    journal: Journal,
    /// The last journal write failed (its error): guidance is withheld until one succeeds.
    journal_failure: Option<String>,
    withheld: u64,
    events_log: Option<EventsLog>,
    events: Vec<TimedEvent>,
    timing: crate::timing::TimingStats,
    /// The fleet map's streams: recent events and the status at 10 Hz while one is open.
    live: crate::map::LiveFeed,
}

impl Shell {
    /// One swarm datagram: each frame that passes the codec goes to the supervisor; refusals
    /// are logged at most once per kind per interval.
    fn on_datagram(&mut self, sup: &mut Supervisor, bytes: &[u8], peer: SocketAddr) -> Vec<Output> {
        let mut o = Vec::new();
        // Our own datagram coming back (a broadcast endpoint): not a message, and not an
        // impersonation of our system id either.
        if self.echoes.contains(&datagram_hash(bytes)) {
            return o;
        }
        for f in self.codec.decode(bytes, signing_timestamp_now()) {
            match f {
                Ok(f) => {
                    let from = u8::try_from(f.header.system_id).unwrap_or(0);
                    o.extend(sup.on_message(self.start.elapsed(), from, &f.msg));
                }
                Err(e) => {
                    if let Some(n) = self.refusals.note(self.start.elapsed(), e.reason()) {
                        let more = laei_proto::refusals::more_since(n);
                        if e.is_auth() {
                            tracing::warn!(%peer, "refused swarm message: {e}{more}");
                        } else {
                            tracing::debug!(%peer, "dropped swarm bytes: {e}{more}");
                        }
                    }
                }
            }
        }
        o
    }

    /// One admin request: its answer (sent once the round is journalled and sent) and what it
    /// changed.
    fn on_admin(&mut self, sup: &mut Supervisor, req: AdminRequest) -> (AdminReply, Vec<Output>) {
        let now = self.start.elapsed();
        match req {
            AdminRequest::Watch => {
                let s = self.status(sup, now);
                (AdminReply::Watch(Box::new(self.live.watch(&s))), Vec::new())
            }
            req => handle(
                sup,
                now,
                req,
                self.codec.signing(),
                self.fingerprint.clone(),
                self.codec.stats(),
            ),
        }
    }

    /// The fleet's status now.
    fn status(&self, sup: &Supervisor, now: Duration) -> FleetStatus {
        fleet_status(
            sup,
            now,
            self.codec.signing(),
            self.fingerprint.clone(),
            self.codec.stats(),
        )
    }

    /// Journals, sends and records the core's outputs, in order; whether a journal write of
    /// this round failed.
    async fn deliver(&mut self, outputs: Vec<Output>) -> bool {
        let mut round_journal_failed = false;
        for o in outputs {
            match o {
                // Persist first: nothing that is sent can be lost by a crash after it.
                Output::Journal(snap) => match self.journal.store_off_thread(snap).await {
                    Ok(()) => self.journal_failure = None,
                    Err(e) => {
                        round_journal_failed = true;
                        if self.journal_failure.is_none() {
                            tracing::error!(
                                "{e}; no guidance is sent until the journal can be written"
                            );
                        }
                        self.journal_failure = Some(e.to_string());
                    }
                },
                // Guidance that is not journalled is not sent (a crash would lose it).
                Output::Send(m) if self.journal_failure.is_some() && is_guidance(&m) => {
                    self.withheld += 1;
                }
                Output::Send(m) => {
                    let bytes = self.codec.encode(&m, signing_timestamp_now());
                    if self.echoes.len() == ECHO_MEMORY {
                        self.echoes.pop_front();
                    }
                    self.echoes.push_back(datagram_hash(&bytes));
                    for e in &self.endpoints {
                        let _ = self.swarm.try_send_to(&bytes, *e);
                    }
                }
                Output::Event(e) => {
                    log_event(&e);
                    let timed = TimedEvent {
                        t: self.start.elapsed().as_secs_f64(),
                        unix_s: unix_now(),
                        event: e,
                    };
                    if let Some(w) = &self.events_log {
                        w.write(&timed);
                    }
                    self.live.event(&timed);
                    self.events.push(timed);
                }
            }
        }
        round_journal_failed
    }

    /// An admin answer as it may go out: a success whose round could not be journalled is a 503.
    fn answer_after(&self, answer: AdminReply, round_journal_failed: bool) -> AdminReply {
        match (
            self.journal_failure
                .as_ref()
                .filter(|_| round_journal_failed),
            answer,
        ) {
            (Some(e), AdminReply::Ok(_)) => AdminReply::Err(
                503,
                format!(
                    "not sent: the journal cannot be written ({e}); it goes out once the journal can be written again"
                ),
            ),
            (_, a) => a,
        }
    }

    /// Writes the current state to the journal after a failed write.
    async fn retry_journal(&mut self, sup: &Supervisor) {
        match self.journal.store_off_thread(sup.snapshot()).await {
            Ok(()) => {
                tracing::warn!(
                    "the journal can be written again; guidance resumes ({} message(s) were withheld)",
                    self.withheld
                );
                self.journal_failure = None;
            }
            Err(e) => self.journal_failure = Some(e.to_string()),
        }
    }

    /// Records how long the round took (and a recovery's compute time).
    fn record_round(&mut self, work: Work, round: Duration, compute: Duration, recovery: bool) {
        match work {
            Work::Tick => self.timing.round.record(round),
            Work::Message => self.timing.message.record(round),
            Work::Admin => self.timing.admin.record(round),
        }
        if recovery {
            self.timing.recoveries.push(crate::timing::RecoveryTiming {
                unix_s: unix_now(),
                compute_us: compute.as_secs_f64() * 1e6,
                round_us: round.as_secs_f64() * 1e6,
            });
        }
    }

    /// What the run did, for [`run`]'s caller.
    fn summary(self, sup: &Supervisor, resumed_from_journal: bool) -> MothershipSummary {
        let stats = self.codec.stats();
        MothershipSummary {
            sysid: sup.sysid(),
            role: sup.role(),
            active_at_end: sup.active(),
            term: sup.term(),
            epoch: sup.epoch(),
            resumed_from_journal,
            journal_writes: self.journal.writes(),
            stats: sup.stats(),
            swarm_accepted: stats.accepted,
            swarm_rejected: stats
                .rejected
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
            swarm_auth_rejected: stats.auth_rejected(),
            timing: self.timing.summary(),
            events: self.events,
        }
    }
}

/// What one turn of the loop did, for its timing.
#[derive(Debug, Clone, Copy)]
enum Work {
    Tick,
    Message,
    Admin,
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn gcs_heartbeat(active: bool) -> ld::MavMessage {
    ld::MavMessage::HEARTBEAT(ld::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: ld::MavType::MAV_TYPE_GCS,
        autopilot: ld::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: ld::MavModeFlag::empty(),
        system_status: if active {
            ld::MavState::MAV_STATE_ACTIVE
        } else {
            ld::MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

/// The fleet's status as `GET /status` and the map's stream show it.
fn fleet_status(
    sup: &Supervisor,
    now: Duration,
    signed: bool,
    fingerprint: Option<String>,
    stats: &laei_proto::CodecStats,
) -> FleetStatus {
    let mut s = FleetStatus::of(sup, now);
    s.signed = signed;
    s.key_fingerprint = fingerprint;
    s.refused = stats
        .rejected
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    s
}

fn handle(
    sup: &mut Supervisor,
    now: Duration,
    req: AdminRequest,
    signed: bool,
    fingerprint: Option<String>,
    stats: &laei_proto::CodecStats,
) -> (AdminReply, Vec<Output>) {
    use crate::supervisor::RequestError;
    let ok = |sup: &Supervisor, o: Vec<Output>| {
        (
            AdminReply::Ok(
                serde_json::json!({ "ok": true, "term": sup.term(), "epoch": sup.epoch() }),
            ),
            o,
        )
    };
    let err = |e: RequestError| {
        let code = if matches!(e, RequestError::Standby(_)) {
            409
        } else {
            400
        };
        (AdminReply::Err(code, e.to_string()), Vec::new())
    };
    match req {
        AdminRequest::Status => {
            let s = fleet_status(sup, now, signed, fingerprint, stats);
            (AdminReply::Ok(admin::status_json(&s)), Vec::new())
        }
        AdminRequest::Arena => (
            AdminReply::Ok(crate::map::arena_json(sup.config())),
            Vec::new(),
        ),
        AdminRequest::Watch => (
            AdminReply::Err(500, "a watch is answered by the loop".into()),
            Vec::new(),
        ),
        AdminRequest::Goals => (
            AdminReply::Ok(serde_json::json!({ "goals": sup.goals() })),
            Vec::new(),
        ),
        AdminRequest::Assign { uav, x, y } => match sup.assign(now, uav, x, y) {
            Ok(o) => ok(sup, o),
            Err(e) => err(e),
        },
        AdminRequest::SetGoals { goals } => match sup.set_goals(now, &goals) {
            Ok(o) => ok(sup, o),
            Err(e) => err(e),
        },
        AdminRequest::Fail { uav } => match sup.mark_failed(now, uav) {
            Ok(o) => ok(sup, o),
            Err(e) => err(e),
        },
        AdminRequest::Params { uav, eta } => {
            let base = uav
                .and_then(|u| sup.eta_of(u).copied())
                .unwrap_or(sup.config().base_eta);
            let e = laei_config::Guidance {
                alpha_safe: eta.alpha_safe.unwrap_or(base.alpha_safe),
                alpha_avoid: eta.alpha_avoid.unwrap_or(base.alpha_avoid),
                v_max: eta.v_max.unwrap_or(base.v_max),
                tau_comm: eta.tau_comm.unwrap_or(base.tau_comm),
                tau_reassign: eta.tau_reassign.unwrap_or(base.tau_reassign),
                rho_recover: eta.rho_recover.unwrap_or(base.rho_recover),
            };
            match sup.set_eta(uav, e) {
                Ok(o) => ok(sup, o),
                Err(e) => err(e),
            }
        }
        AdminRequest::Command { uav, command } => {
            let c = match command.as_str() {
                "start" => ld::LaeiCommand::LAEI_COMMAND_START,
                "hold" => ld::LaeiCommand::LAEI_COMMAND_HOLD,
                "land" => ld::LaeiCommand::LAEI_COMMAND_LAND,
                "rtl" => ld::LaeiCommand::LAEI_COMMAND_RTL,
                other => {
                    return (
                        AdminReply::Err(
                            400,
                            format!("command {other:?}: expected start, hold, land or rtl"),
                        ),
                        Vec::new(),
                    );
                }
            };
            match sup.command(uav, c) {
                Ok(o) => {
                    // Each addressed UAV and the sequence number its LAEI_ACK will carry, so the
                    // console can report every UAV's own answer.
                    let seq = o.iter().find_map(|out| match out {
                        Output::Send(ld::MavMessage::LAEI_MISSION_COMMAND(c)) => Some(c.seq),
                        _ => None,
                    });
                    let addressed: Vec<u8> = match uav {
                        Some(id) => vec![id],
                        None => sup.uavs().map(|r| r.id).collect(),
                    };
                    let seq: std::collections::BTreeMap<String, u32> = addressed
                        .iter()
                        .filter_map(|id| Some((id.to_string(), seq?)))
                        .collect();
                    (
                        AdminReply::Ok(serde_json::json!({
                            "ok": true,
                            "term": sup.term(),
                            "epoch": sup.epoch(),
                            "seq": seq,
                        })),
                        o,
                    )
                }
                Err(e) => err(e),
            }
        }
        AdminRequest::Reinstate { uav } => match sup.reinstate(now, uav) {
            Ok(o) => ok(sup, o),
            Err(e) => err(e),
        },
        AdminRequest::Launch { uavs, force } => match sup.launch(uavs.as_deref(), force) {
            Ok((plan, o)) => {
                let seq: std::collections::BTreeMap<String, u32> = o
                    .iter()
                    .filter_map(|out| match out {
                        Output::Send(ld::MavMessage::LAEI_MISSION_COMMAND(c)) => {
                            Some((c.target_uav.to_string(), c.seq))
                        }
                        _ => None,
                    })
                    .collect();
                (
                    AdminReply::Ok(serde_json::json!({
                        "ok": true,
                        "term": sup.term(),
                        "epoch": sup.epoch(),
                        "sent": plan.sent,
                        "seq": seq,
                        "held": plan.held,
                    })),
                    o,
                )
            }
            Err(e) => err(e),
        },
    }
}

/// The events file: lines go to a writer thread, so the supervisor's loop never waits on it.
struct EventsLog(std::sync::mpsc::Sender<String>);

impl EventsLog {
    fn open(path: &std::path::Path) -> Result<Self, DaemonError> {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|source| DaemonError::Socket {
                what: format!("events log {}", path.display()),
                source,
            })?;
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        std::thread::spawn(move || {
            for line in rx {
                if f.write_all(line.as_bytes())
                    .and_then(|()| f.flush())
                    .is_err()
                {
                    break;
                }
            }
        });
        Ok(Self(tx))
    }

    fn write(&self, e: &TimedEvent) {
        if let Ok(mut line) = serde_json::to_string(e) {
            line.push('\n');
            let _ = self.0.send(line);
        }
    }
}

/// Guidance, which must be journalled before it is sent (heartbeats are not).
fn is_guidance(m: &laei_proto::dialect::MavMessage) -> bool {
    use laei_proto::dialect::MavMessage as M;
    matches!(
        m,
        M::LAEI_GOAL_ASSIGNMENT(_) | M::LAEI_ETA(_) | M::LAEI_MISSION_COMMAND(_)
    )
}

/// How many of its own last datagrams the daemon recognises when they come back.
const ECHO_MEMORY: usize = 256;

fn datagram_hash(bytes: &[u8]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    bytes.hash(&mut h);
    h.finish()
}

fn log_event(e: &SupervisorEvent) {
    match e {
        SupervisorEvent::UavFailed { id, reason, .. } => {
            tracing::warn!("UAV {id} failed: {reason}")
        }
        SupervisorEvent::Recovery {
            failed,
            operational,
            coverage_before,
            coverage_after,
            ..
        } => tracing::info!(
            "recovery after {failed:?}: {} UAVs re-cover the region, coverage {:.1} % -> {:.1} %",
            operational.len(),
            100.0 * coverage_before,
            100.0 * coverage_after
        ),
        SupervisorEvent::Reassigned {
            swaps,
            cost_before,
            cost_after,
        } => tracing::info!(
            "pairwise exchange: {swaps} swap(s), total distance {cost_before:.3} -> {cost_after:.3}"
        ),
        SupervisorEvent::StallSwap { stalled, parked } => {
            tracing::info!("UAV {stalled} stalled beside UAV {parked} on its goal: they swap goals")
        }
        SupervisorEvent::TookOver { term, silent_s, .. } => {
            tracing::warn!("no active supervisor for {silent_s:.1} s: taking over with term {term}")
        }
        SupervisorEvent::SteppedDown { term, by } => {
            tracing::warn!("supervisor {by} has term {term}: stepping down to standby")
        }
        SupervisorEvent::Mirrored { term, from } => {
            tracing::info!("standby: mirroring supervisor {from} (term {term})")
        }
        SupervisorEvent::OwnIdHeard { msgid, count } => tracing::error!(
            "ALARM: message {msgid} with this supervisor's own system id came from another \
             sender ({count} so far): someone is impersonating it, or two supervisors share an id"
        ),
        SupervisorEvent::Reinstated { id, goals } => tracing::warn!(
            "UAV {id} reinstated by the operator; goals now {:?}",
            goals.iter().map(|(u, g)| (*u, g.pos)).collect::<Vec<_>>()
        ),
        SupervisorEvent::MirrorRefused { from, reason } => {
            tracing::warn!("standby: not mirroring supervisor {from}: {reason}")
        }
    }
}

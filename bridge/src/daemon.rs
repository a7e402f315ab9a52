//! The tokio shell around [`Bridge`]: owns the PX4 link, the swarm socket and the loop timer.

use crate::BridgeError;
use crate::latency::{LatencyHistogram, LatencySummary};
use crate::offboard::GuidanceEvent;
use crate::offboard::{Bridge, Event, ONBOARD_COMPONENT, Output};
use crate::streams::StreamEvent;
use crate::ticker::Ticker;
use laei_link::{ConnectionSpec, Encoder, Link};
use laei_proto::{BRIDGE_COMPONENT, Codec, SigningKey, signing_timestamp_now};
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::Instant;

/// How the daemon is wired.
#[derive(Debug, Clone)]
pub struct DaemonOptions {
    pub px4: ConnectionSpec,
    /// Where to receive swarm state (`HOST:PORT`).
    pub swarm_bind: String,
    /// Where to send our state.
    pub swarm_endpoints: Vec<String>,
    /// Exit once the vehicle has landed and disarmed at the end of the mission. Without it the
    /// daemon stays up (and does not fly again until restarted).
    pub exit_after_landing: bool,
    /// The swarm link's signing key (`[swarm] key_file`); `None`: unsigned.
    pub swarm_key: Option<SigningKey>,
    /// Where the signed streams' last timestamps are kept across restarts (`--swarm-state`).
    pub swarm_state: Option<std::path::PathBuf>,
    /// Told once, when the sockets are open, where they are (`laei bridge` prints it as its
    /// `READY {json}` line on stdout, for whoever started it).
    pub ready: Option<tokio::sync::mpsc::UnboundedSender<BridgeReady>>,
    /// Each [`STATS_PERIOD`]'s loop figures, as they are logged, go here too ([`LoopStats`]);
    /// `laei bridge --stats FILE` writes them as JSON lines.
    pub stats: Option<tokio::sync::mpsc::UnboundedSender<LoopStats>>,
}

/// One [`STATS_PERIOD`] of the loop: setpoint latency quantiles and what came and went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LoopStats {
    pub uav: u32,
    /// Seconds since the daemon started, at the end of the period.
    pub t_s: u64,
    pub ticks: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
    pub setpoints: u64,
    pub px4_frames_in: u64,
    pub px4_bad_frames: u64,
    pub swarm_rejected: u64,
}

/// Where a bridge's sockets are, once they are open.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BridgeReady {
    pub uav: u32,
    /// The PX4 link as configured (`udpin:0.0.0.0:14540`, `serial:…`).
    pub px4: String,
    /// The PX4 link's local socket, for UDP and TCP links.
    pub px4_local: Option<SocketAddr>,
    /// Where it receives the swarm link.
    pub swarm: Option<SocketAddr>,
}

/// What the daemon did, returned when it exits.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    pub id: u32,
    pub final_phase: String,
    pub yielded_reason: Option<String>,
    /// The same as a machine-readable kind: `failsafe`, `mode_changed`, `outside_disarm`,
    /// `px4_link_lost`, `own_stall`, `operator_rtl`, `already_flying`.
    pub yield_kind: Option<String>,
    /// ARM requests sent to PX4 in the run.
    pub arm_requests: u64,
    pub setpoints_sent: u64,
    pub safety_interventions: u64,
    pub px4_frames_in: u64,
    pub px4_garbage_bytes: u64,
    pub px4_bad_frames: u64,
    /// Datagrams on a udpin PX4 link from an address other than the pinned autopilot, dropped.
    pub px4_foreign_datagrams: u64,
    /// Swarm-link frames refused (damaged, or failing signature checks) and peer states refused.
    pub swarm_rejected: u64,
    /// Of those, refused for signing reasons (unsigned, forged, replayed).
    pub swarm_auth_rejected: u64,
    pub guidance: crate::guidance::GuidanceStats,
    /// The assignment flown at the end: term, epoch, goal.
    pub final_term: u32,
    pub final_epoch: u32,
    pub final_goal: [f64; 2],
    /// `policy` or `fallback`.
    pub controller: String,
    pub policy_steps: u64,
    pub policy_failures: u64,
    /// Control steps the navigator flew to get the learned controller out of a stall.
    pub escape_steps: u64,
    /// The streams of `[px4] mute_streams` PX4 turned off on the bridge's link.
    pub muted_streams: Vec<String>,
    /// Loop latency over the run: from the instant a setpoint tick was due to the instant its
    /// outputs were on the sockets (timer lateness + control step + encoding + sending).
    pub loop_latency: LatencySummary,
}

/// How often the daemon logs its `loop stats` line (latency quantiles and counters of the last
/// period), for soak runs and for an operator tailing the log.
pub const STATS_PERIOD: Duration = Duration::from_secs(60);

/// Runs the bridge until the mission is over (with `exit_after_landing`: landed by the bridge,
/// or landed and disarmed by PX4 after the bridge yielded) or `stop` resolves.
pub async fn run(
    mut bridge: Bridge,
    opts: DaemonOptions,
    stop: impl std::future::Future<Output = ()>,
) -> Result<RunSummary, BridgeError> {
    let mut shell = Shell::open(&bridge, &opts).await?;
    shell.announce(&bridge, &opts);
    let mut streams = laei_proto::StreamState::open(opts.swarm_state.clone(), &mut shell.codec);
    let period = Duration::from_secs_f64(1.0 / bridge.config().control.setpoint_rate_hz);
    let timer_err = |source| BridgeError::Socket {
        what: "setpoint timer".into(),
        source,
    };
    let mut timer = Ticker::new(period).map_err(timer_err)?;
    let mut buf = vec![0u8; 2048];
    let mut warned_silent = false;
    let mut stats = StatsPeriod::new();
    tokio::pin!(stop);
    loop {
        let mut due: Option<Instant> = None;
        let outputs = tokio::select! {
            _ = &mut stop => break,
            scheduled = timer.tick() => {
                due = Some(scheduled.map_err(timer_err)?);
                let (now, outs) = shell.on_tick(&mut bridge);
                if !warned_silent && now > Duration::from_secs(5) && bridge.px4().mode.is_none() {
                    warned_silent = true;
                    tracing::warn!(uav = shell.id, "no heartbeat from PX4 system {} on {} yet; still trying", bridge.config().px4_sysid, opts.px4);
                }
                outs
            }
            // TCP and serial links (a paced UDP link's frames are read on the tick above).
            frame = shell.link.recv() => {
                let Some(frame) = frame else { return Err(BridgeError::LinkClosed) };
                let now = shell.start.elapsed();
                let mut outs = bridge.on_mavlink(now, &frame.header, &frame.msg);
                // The rest of a burst in the same turn of the loop.
                handle_queued(&mut bridge, &mut shell.link, now, &mut outs);
                outs
            }
            r = shell.swarm.recv_from(&mut buf) => match r {
                Ok((n, peer)) => shell.on_swarm_datagram(&mut bridge, buf.get(..n).unwrap_or_default(), peer),
                Err(_) => Vec::new(),
            },
        };
        streams.maybe_save(&shell.codec);
        shell.deliver(outputs);
        if let Some(due) = due {
            stats.after_tick(due, &shell, &bridge, opts.stats.as_ref());
        }
        if opts.exit_after_landing && (bridge.finished() || bridge.yielded_and_down()) {
            break;
        }
    }
    streams.save_now(&shell.codec);
    Ok(shell.summary(&bridge, &stats.run_hist))
}

/// The daemon's sockets and encoders around the [`Bridge`] core.
struct Shell {
    id: u32,
    start: Instant,
    link: Link,
    swarm: UdpSocket,
    endpoints: Vec<SocketAddr>,
    enc: Encoder,
    codec: Codec,
    refusals: laei_proto::RefusalLog,
}

impl Shell {
    /// Opens the PX4 link, binds the swarm socket and resolves the swarm endpoints.
    async fn open(bridge: &Bridge, opts: &DaemonOptions) -> Result<Self, BridgeError> {
        // Read on the setpoint tick, not per PX4 burst: most of the bridge's CPU was wake-ups.
        // On a udpin link the first peer that speaks as PX4's autopilot is the only one heard.
        let link = Link::open_paced_pinned(
            &opts.px4,
            laei_link::transport::AutopilotId {
                system_id: bridge.config().px4_sysid,
                component_id: 1,
            },
        )
        .await?;
        let swarm =
            UdpSocket::bind(&opts.swarm_bind)
                .await
                .map_err(|source| BridgeError::Socket {
                    what: format!("swarm socket {}", opts.swarm_bind),
                    source,
                })?;
        laei_link::transport::grow_receive_buffer(&swarm, "swarm");
        swarm
            .set_broadcast(true)
            .map_err(|source| BridgeError::Socket {
                what: "SO_BROADCAST".into(),
                source,
            })?;
        let mut endpoints: Vec<SocketAddr> = Vec::new();
        for e in &opts.swarm_endpoints {
            let addr = tokio::net::lookup_host(e)
                .await
                .ok()
                .and_then(|mut a| a.next())
                .ok_or_else(|| BridgeError::Socket {
                    what: format!("swarm endpoint {e}"),
                    source: std::io::Error::other("does not resolve"),
                })?;
            endpoints.push(addr);
        }
        let id = bridge.config().id;
        let codec = Codec::new(
            u8::try_from(id).unwrap_or(0),
            BRIDGE_COMPONENT,
            opts.swarm_key.clone(),
        )
        .with_clock_window(bridge.config().clock_window);
        Ok(Self {
            id,
            start: Instant::now(),
            link,
            swarm,
            endpoints,
            enc: Encoder::new(bridge.config().px4_sysid, ONBOARD_COMPONENT),
            codec,
            refusals: laei_proto::RefusalLog::default(),
        })
    }

    /// Logs where the sockets are and what the bridge waits for, and sends the READY report.
    fn announce(&self, bridge: &Bridge, opts: &DaemonOptions) {
        tracing::info!(
            uav = self.id,
            px4 = %opts.px4,
            local = ?self.link.local_addr(),
            swarm = ?self.swarm.local_addr().ok(),
            receive_buffer = ?self.link.receive_buffer(),
            "bridge up; waiting for PX4 (system {}); {}",
            bridge.config().px4_sysid,
            if bridge.config().auto_launch {
                "it launches itself once its checklist is go (--auto-launch)"
            } else {
                "on the ground until the leading mothership sends a launch (laei fleet launch)"
            }
        );
        if let Some(tx) = &opts.ready {
            let _ = tx.send(BridgeReady {
                uav: self.id,
                px4: opts.px4.to_string(),
                px4_local: self.link.local_addr(),
                swarm: self.swarm.local_addr().ok(),
            });
        }
        if opts.swarm_key.is_some() {
            tracing::info!(
                uav = self.id,
                "swarm link signed; unsigned, forged and replayed messages are refused"
            );
        }
    }

    /// The setpoint tick: what PX4 sent since the last tick, read and handled now, then the
    /// bridge's tick (one wake-up per setpoint period on a UDP link).
    /// Returns the tick's time, taken once the link has been read (as before the split: frames
    /// stamped on reading are never newer than the tick that handles them).
    fn on_tick(&mut self, bridge: &mut Bridge) -> (Duration, Vec<Output>) {
        self.link.pace();
        let now = self.start.elapsed();
        let mut outs = Vec::new();
        handle_queued(bridge, &mut self.link, now, &mut outs);
        outs.extend(bridge.tick(now));
        (now, outs)
    }

    /// One swarm datagram: each frame that passes the codec goes to the bridge; refusals are
    /// logged at most once per kind per interval.
    fn on_swarm_datagram(
        &mut self,
        bridge: &mut Bridge,
        bytes: &[u8],
        peer: SocketAddr,
    ) -> Vec<Output> {
        let mut outs = Vec::new();
        for frame in self.codec.decode(bytes, signing_timestamp_now()) {
            match frame {
                Ok(f) => {
                    let from = u8::try_from(f.header.system_id).unwrap_or(0);
                    outs.extend(bridge.on_swarm(self.start.elapsed(), from, &f.msg));
                }
                Err(e) => {
                    if let Some(n) = self.refusals.note(self.start.elapsed(), e.reason()) {
                        let more = laei_proto::refusals::more_since(n);
                        if e.is_auth() {
                            tracing::warn!(uav = self.id, %peer, "refused swarm message: {e}{more}");
                        } else {
                            tracing::debug!(uav = self.id, %peer, "dropped swarm bytes: {e}{more}");
                        }
                    }
                }
            }
        }
        outs
    }

    /// Puts the core's outputs on the sockets and in the log.
    fn deliver(&mut self, outputs: Vec<Output>) {
        let id = self.id;
        for o in outputs {
            match o {
                Output::Mavlink(m) => self.link.send(self.enc.encode(&m)),
                Output::Swarm(s) => {
                    let bytes = self.codec.encode(&s, signing_timestamp_now());
                    for e in &self.endpoints {
                        let _ = self.swarm.try_send_to(&bytes, *e);
                    }
                }
                Output::Event(Event::Guidance(GuidanceEvent::Refused {
                    what,
                    from,
                    reason,
                    quiet: true,
                })) => tracing::debug!(uav = id, "ignored {what} from {from}: {reason}"),
                Output::Event(Event::Guidance(GuidanceEvent::Refused {
                    what,
                    from,
                    reason,
                    ..
                })) => {
                    // Counted in the guidance stats; logged at most once per kind per interval.
                    if let Some(n) = self.refusals.note(self.start.elapsed(), what) {
                        let more = laei_proto::refusals::more_since(n);
                        tracing::warn!(uav = id, "ignored {what} from {from}: {reason}{more}");
                    }
                }
                Output::Event(ev) => log_event(id, &ev),
            }
        }
    }

    /// Swarm frames and peer states refused so far (damaged, failing signature checks, unknown).
    fn swarm_rejected(&self, bridge: &Bridge) -> u64 {
        bridge.neighbors().rejected()
            + bridge.neighbors().unknown()
            + self.codec.stats().rejected_total()
    }

    /// What the run did, for [`run`]'s caller.
    fn summary(&self, bridge: &Bridge, run_hist: &LatencyHistogram) -> RunSummary {
        let stats = self.link.stats();
        let c = bridge.counters();
        RunSummary {
            id: self.id,
            final_phase: bridge.phase().name().to_string(),
            yielded_reason: bridge.yield_reason().map(|r| r.to_string()),
            yield_kind: bridge.yield_reason().map(|r| {
                format!("{:?}", r.wire())
                    .trim_start_matches("LAEI_YIELD_REASON_")
                    .to_ascii_lowercase()
            }),
            arm_requests: c.arm_requests,
            setpoints_sent: c.setpoints,
            safety_interventions: c.safety_interventions,
            px4_frames_in: laei_link::LinkStats::get(&stats.frames_in),
            px4_garbage_bytes: laei_link::LinkStats::get(&stats.garbage_bytes),
            px4_bad_frames: laei_link::LinkStats::get(&stats.bad_frames),
            px4_foreign_datagrams: laei_link::LinkStats::get(&stats.foreign_datagrams),
            swarm_rejected: self.swarm_rejected(bridge),
            swarm_auth_rejected: self.codec.stats().auth_rejected(),
            guidance: bridge.guidance().stats(),
            final_term: bridge.guidance().assignment().term,
            final_epoch: bridge.guidance().assignment().epoch,
            final_goal: [bridge.goal().x, bridge.goal().y],
            controller: bridge.controller_name().to_string(),
            policy_steps: c.policy_steps,
            policy_failures: c.policy_failures,
            escape_steps: c.escape_steps,
            muted_streams: bridge
                .muted_streams()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            loop_latency: LatencySummary::from(run_hist),
        }
    }
}

/// The loop's latency over the run and over the current [`STATS_PERIOD`], and the counters at
/// the period's start.
struct StatsPeriod {
    run_hist: LatencyHistogram,
    period_hist: LatencyHistogram,
    next: Instant,
    /// Setpoints, PX4 frames in, PX4 bad frames, swarm refusals at the period's start.
    base: (u64, u64, u64, u64),
}

impl StatsPeriod {
    fn new() -> Self {
        Self {
            run_hist: LatencyHistogram::default(),
            period_hist: LatencyHistogram::default(),
            next: Instant::now() + STATS_PERIOD,
            base: (0, 0, 0, 0),
        }
    }

    /// Records a setpoint tick that was `due` and, at the end of a period, logs and sends its
    /// [`LoopStats`].
    fn after_tick(
        &mut self,
        due: Instant,
        shell: &Shell,
        bridge: &Bridge,
        tx: Option<&tokio::sync::mpsc::UnboundedSender<LoopStats>>,
    ) {
        let now = Instant::now();
        self.run_hist.record(now.saturating_duration_since(due));
        self.period_hist.record(now.saturating_duration_since(due));
        if now < self.next {
            return;
        }
        self.next = now + STATS_PERIOD;
        let stats = shell.link.stats();
        let counters = (
            bridge.counters().setpoints,
            laei_link::LinkStats::get(&stats.frames_in),
            laei_link::LinkStats::get(&stats.bad_frames),
            shell.swarm_rejected(bridge),
        );
        let p = LatencySummary::from(&self.period_hist);
        let ls = LoopStats {
            uav: shell.id,
            t_s: shell.start.elapsed().as_secs(),
            ticks: p.samples,
            p50_us: p.p50_us,
            p99_us: p.p99_us,
            max_us: p.max_us,
            setpoints: counters.0 - self.base.0,
            px4_frames_in: counters.1 - self.base.1,
            px4_bad_frames: counters.2 - self.base.2,
            swarm_rejected: counters.3 - self.base.3,
        };
        tracing::info!(
            uav = ls.uav,
            ticks = ls.ticks,
            p50_us = ls.p50_us,
            p99_us = ls.p99_us,
            max_us = ls.max_us,
            setpoints = ls.setpoints,
            px4_frames_in = ls.px4_frames_in,
            px4_bad_frames = ls.px4_bad_frames,
            swarm_rejected = ls.swarm_rejected,
            "loop stats"
        );
        if let Some(tx) = tx {
            let _ = tx.send(ls);
        }
        self.base = counters;
        self.period_hist.clear();
    }
}

/// Hands the bridge every PX4 frame the link has already received.
fn handle_queued(bridge: &mut Bridge, link: &mut Link, now: Duration, outs: &mut Vec<Output>) {
    while let Some(f) = link.try_recv() {
        outs.extend(bridge.on_mavlink(now, &f.header, &f.msg));
    }
}

fn detail_suffix(detail: &Option<String>) -> String {
    detail
        .as_ref()
        .map(|d| format!(": {d}"))
        .unwrap_or_default()
}

fn log_event(id: u32, ev: &Event) {
    use laei_link::monitor::LinkEvent;
    match ev {
        Event::Phase { from, to } => tracing::info!(uav = id, "{from} -> {to}"),
        Event::Px4Link(LinkEvent::Connected) => tracing::info!(uav = id, "PX4 heartbeat received"),
        Event::Px4Link(LinkEvent::Lost { silent_for }) => tracing::warn!(
            uav = id,
            "PX4 link lost: no heartbeat for {:.1} s",
            silent_for.as_secs_f64()
        ),
        Event::Px4Link(LinkEvent::Recovered { after }) => tracing::info!(
            uav = id,
            "PX4 link recovered after {:.1} s",
            after.as_secs_f64()
        ),
        Event::CommandRejected { command, result } => {
            tracing::warn!(uav = id, "PX4 rejected {command:?}: {result}")
        }
        Event::CommandTimedOut { command, attempts } => tracing::warn!(
            uav = id,
            "no COMMAND_ACK for {command:?} after {attempts} attempts"
        ),
        Event::CommandSuperseded { command, by } => tracing::warn!(
            uav = id,
            "{command:?} retired unanswered: the operator's {by} comes first"
        ),
        Event::Blocking { checks, detail } if checks.is_empty() => {
            tracing::info!(uav = id, "launch checklist: go{}", detail_suffix(detail))
        }
        Event::Blocking { checks, detail } => tracing::warn!(
            uav = id,
            "launch checklist: no-go ({}){}",
            crate::offboard::launch_check_names(*checks),
            detail_suffix(detail)
        ),
        Event::Yielded { reason } => tracing::warn!(uav = id, "stopped commanding: {reason}"),
        Event::LaunchAccepted { forced } => tracing::info!(
            uav = id,
            "launch{}: priming, then ARM once PX4's pre-arm checks pass",
            if *forced { " (forced)" } else { "" }
        ),
        Event::LaunchRefused { failed } => tracing::warn!(
            uav = id,
            "launch refused: no-go ({})",
            crate::offboard::launch_check_names(*failed)
        ),
        Event::LaunchAbandoned { reason } => {
            tracing::warn!(uav = id, "launch abandoned, ready again: {reason}")
        }
        Event::ClimbTimedOut => tracing::warn!(
            uav = id,
            "mission altitude not reached within climb_timeout_s; landing"
        ),
        Event::Px4Text { severity, text } => {
            tracing::info!(uav = id, "PX4 says ({severity:?}): {text}")
        }
        Event::GoalReached => tracing::info!(uav = id, "goal reached; holding"),
        Event::Stream(StreamEvent::Muted { name }) => {
            tracing::info!(
                uav = id,
                "PX4 stopped streaming {name} on this link (mute_streams)"
            )
        }
        Event::Stream(StreamEvent::Kept { name, reason }) => {
            tracing::warn!(uav = id, "PX4 keeps streaming {name}: {reason}")
        }
        Event::PolicyFailed { reason } => {
            tracing::warn!(uav = id, "policy gave no usable action ({reason}); holding")
        }
        Event::Escape(crate::escape::Change::Started { dist }) => tracing::warn!(
            uav = id,
            "policy stalled {dist:.2} units from the goal; the navigator flies the way out"
        ),
        Event::Escape(crate::escape::Change::Ended { dist }) => tracing::info!(
            uav = id,
            "stall escaped ({dist:.2} units from the goal); the policy flies again"
        ),
        Event::Guidance(g) => match g {
            GuidanceEvent::Associated {
                term,
                sysid,
                previous,
            } => tracing::info!(
                uav = id,
                "following supervisor {sysid} (term {term}){}",
                previous.map(|p| format!(", was {p}")).unwrap_or_default()
            ),
            GuidanceEvent::Obeyed { what, detail } => tracing::info!(uav = id, "{what}: {detail}"),
            GuidanceEvent::Refused {
                what, from, reason, ..
            } => {
                tracing::warn!(uav = id, "ignored {what} from {from}: {reason}")
            }
            GuidanceEvent::Fallback => tracing::warn!(
                uav = id,
                "no guidance for tau_comm: fallback autonomy with the last assignment and eta"
            ),
            GuidanceEvent::Guided { sysid, term } => {
                tracing::info!(uav = id, "guided again by supervisor {sysid} (term {term})")
            }
            GuidanceEvent::Command { command, applied } => {
                tracing::info!(
                    uav = id,
                    "operator command {command}: {}",
                    if *applied {
                        "applied"
                    } else {
                        "not possible now"
                    }
                )
            }
        },
        Event::MissionComplete { reason } => {
            tracing::info!(uav = id, "mission complete ({reason}); landing")
        }
    }
}

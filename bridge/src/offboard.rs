//! The bridge's sans-IO core: PX4 link state, the offboard state machine and the control loop.
//!
//! Inputs are PX4's MAVLink messages, neighbours' states and time; outputs are MAVLink messages to
//! send, the state to publish to the swarm, and events to log. The tokio shell calls
//! [`Bridge::tick`] at the setpoint rate; the core decides what is due.
//!
//! ```text
//! WaitPx4 ─heartbeat─▶ WaitPosition ─valid LOCAL_POSITION_NED─▶ Priming (setpoints ≥ 20 Hz)
//!   ─prime_s─▶ Arming ─ACCEPTED─▶ EnteringOffboard ─ACCEPTED + heartbeat OFFBOARD─▶ Climbing
//!   ─at altitude─▶ Mission (control loop; hold at goal) ─every UAV done + hold_s─▶ Landing
//!   ─landed and disarmed─▶ Landed
//! any flying phase ─mode changed by someone else (pilot, failsafe) or disarmed─▶ Yielded
//! ```
//! In `Yielded` the bridge sends no setpoint and no command: it never fights for control.

use crate::controller::{CircleObstacle, ControlParams, Gains, Neighbor};
use crate::guidance::GuidanceState;
use crate::learned::Learned;
use crate::navigator::{Navigator, NeighborInfo};
use crate::safety::{self, SafetyLimits};
use crate::streams::{StreamEvent, StreamTrimmer};
use crate::swarm::NeighborTable;
use laei_config::{Control, Guidance, Mission, Px4Link};
use laei_link::command::{CommandOutcome, CommandTracker, command_long};
use laei_link::monitor::{HeartbeatMonitor, LinkEvent};
use laei_link::px4::{self, Px4Mode};
use laei_transforms::{NedPos, NedVel, Transform, VmasPos, VmasVel};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message};
use std::time::Duration;

mod swarm_io;
pub use swarm_io::GuidanceEvent;

/// Velocity-only `SET_POSITION_TARGET_LOCAL_NED`: position, acceleration, yaw and yaw rate ignored.
pub const VELOCITY_ONLY_MASK: u16 = 0x0DC7;
/// MAVLink component id of an onboard computer.
pub const ONBOARD_COMPONENT: u8 = 191;
const AUTOPILOT_COMPONENT: u8 = 1;
const RETRY_AFTER_REJECT: Duration = Duration::from_secs(2);
const OFFBOARD_CONFIRM: Duration = Duration::from_secs(3);
const ALTITUDE_TOLERANCE_M: f64 = 0.3;
/// Neighbour states younger than this are extrapolated by their velocity.
const FRESH: Duration = Duration::from_millis(300);

/// Where the bridge is in its mission.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    WaitPx4,
    WaitPosition,
    Priming { since: Duration },
    Arming,
    EnteringOffboard { since: Duration },
    Climbing,
    Mission,
    Landing,
    Landed,
    Yielded { reason: String },
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::WaitPx4 => "wait_px4",
            Phase::WaitPosition => "wait_position",
            Phase::Priming { .. } => "priming",
            Phase::Arming => "arming",
            Phase::EnteringOffboard { .. } => "entering_offboard",
            Phase::Climbing => "climbing",
            Phase::Mission => "mission",
            Phase::Landing => "landing",
            Phase::Landed => "landed",
            Phase::Yielded { .. } => "yielded",
        }
    }

    /// Phases in which this bridge commands the vehicle in OFFBOARD.
    fn in_control(&self) -> bool {
        matches!(self, Phase::Climbing | Phase::Mission)
    }
}

/// Something worth logging.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Phase {
        from: &'static str,
        to: &'static str,
    },
    Px4Link(LinkEvent),
    CommandRejected {
        command: MavCmd,
        result: String,
    },
    CommandTimedOut {
        command: MavCmd,
        attempts: u32,
    },
    Yielded {
        reason: String,
    },
    GoalReached,
    /// The policy gave no usable action this step; the bridge holds.
    PolicyFailed {
        reason: String,
    },
    MissionComplete {
        reason: &'static str,
    },
    /// Guidance from a supervisor was obeyed, refused, or the bridge changed supervisor or mode.
    Guidance(crate::offboard::swarm_io::GuidanceEvent),
    /// A stream of `[px4] mute_streams` was turned off, or PX4 keeps sending it.
    Stream(StreamEvent),
}

/// What the core asks the shell to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Mavlink(MavMessage),
    /// A message for the swarm link (state, acknowledgements).
    Swarm(laei_proto::dialect::MavMessage),
    Event(Event),
}

/// Everything the core needs to fly one UAV.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    pub id: u32,
    pub px4_sysid: u8,
    pub transform: Transform,
    pub goal: VmasPos,
    pub obstacles: Vec<CircleObstacle>,
    /// Fleet ids of the other UAVs (the mission ends when each is done or gone).
    pub peers: Vec<u32>,
    pub mission: Mission,
    pub guidance: Guidance,
    pub control: Control,
    pub px4: Px4Link,
    pub gains: Gains,
}

/// What the bridge knows of its PX4.
#[derive(Debug, Clone, Default)]
pub struct Px4State {
    pub mode: Option<Px4Mode>,
    pub armed: bool,
    pub system_status: Option<MavState>,
    pub landed: Option<MavLandedState>,
    pub position: Option<(Duration, NedPos, NedVel)>,
}

/// Counters for the status line and the benchmark.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counters {
    pub setpoints: u64,
    pub control_steps: u64,
    pub safety_interventions: u64,
    pub foreign_messages: u64,
    /// Control steps flown by the learned policy, and steps it failed (held instead).
    pub policy_steps: u64,
    pub policy_failures: u64,
}

#[derive(Debug)]
pub struct Bridge {
    cfg: BridgeConfig,
    phase: Phase,
    px4: Px4State,
    monitor: HeartbeatMonitor,
    commands: CommandTracker,
    neighbors: NeighborTable,
    next_heartbeat: Duration,
    next_control: Duration,
    /// The last control output (NED velocity) and when it was computed.
    command: Option<(Duration, NedVel)>,
    retry_at: Option<Duration>,
    at_goal_since: Option<Duration>,
    all_done_since: Option<Duration>,
    airborne_since: Option<Duration>,
    navigator: Navigator,
    /// The learned controller; `None` flies the fallback.
    learned: Option<Box<Learned>>,
    counters: Counters,
    guidance: GuidanceState,
    next_state: Duration,
    /// Holding on an operator's HOLD until START.
    holding: bool,
    battery_pct: i8,
    link: swarm_io::LinkQuality,
    streams: StreamTrimmer,
}

impl Bridge {
    pub fn new(cfg: BridgeConfig) -> Self {
        let monitor = HeartbeatMonitor::new(secs(cfg.px4.heartbeat_timeout_s));
        let commands =
            CommandTracker::new(secs(cfg.px4.command_timeout_s), cfg.px4.command_attempts);
        let neighbors = NeighborTable::new(cfg.id);
        let navigator = Navigator::new(cfg.gains);
        let streams = StreamTrimmer::new(
            &cfg.px4.mute_streams,
            (cfg.px4_sysid, AUTOPILOT_COMPONENT),
            secs(cfg.px4.command_timeout_s),
            cfg.px4.command_attempts,
        );
        let guidance = GuidanceState::new(
            u8::try_from(cfg.id).unwrap_or(0),
            cfg.goal,
            cfg.guidance,
            cfg.mission.bounds,
        );
        Self {
            guidance,
            next_state: Duration::ZERO,
            holding: false,
            battery_pct: -1,
            link: swarm_io::LinkQuality::default(),
            streams,
            cfg,
            phase: Phase::WaitPx4,
            px4: Px4State::default(),
            monitor,
            commands,
            neighbors,
            next_heartbeat: Duration::ZERO,
            next_control: Duration::ZERO,
            command: None,
            retry_at: None,
            at_goal_since: None,
            all_done_since: None,
            airborne_since: None,
            navigator,
            learned: None,
            counters: Counters::default(),
        }
    }

    /// A bridge flying the learned `policy` (the fallback controller stays for [`Phase`]s and
    /// tests that ask for it).
    pub fn with_policy(cfg: BridgeConfig, policy: laei_policy::Policy) -> Self {
        let mut b = Self::new(cfg);
        b.learned = Some(Box::new(Learned::new(policy)));
        b
    }

    /// `"policy"` or `"fallback"`.
    pub fn controller_name(&self) -> &'static str {
        if self.learned.is_some() {
            "policy"
        } else {
            "fallback"
        }
    }

    /// The learned controller, when one flies.
    pub fn learned(&self) -> Option<&Learned> {
        self.learned.as_deref()
    }

    pub fn phase(&self) -> &Phase {
        &self.phase
    }
    pub fn px4(&self) -> &Px4State {
        &self.px4
    }
    pub fn counters(&self) -> Counters {
        self.counters
    }
    pub fn neighbors(&self) -> &NeighborTable {
        &self.neighbors
    }
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }
    /// The streams of `[px4] mute_streams` PX4 has turned off on this link.
    pub fn muted_streams(&self) -> Vec<&'static str> {
        self.streams.muted()
    }
    pub fn finished(&self) -> bool {
        matches!(self.phase, Phase::Landed)
    }

    /// The bridge yielded (PX4 failsafe, pilot, operator RTL) and PX4 has since landed and
    /// disarmed the vehicle: nothing is left for this bridge to do in this mission. It never
    /// takes control back by itself; flying again is a new mission (a new bridge run).
    pub fn yielded_and_down(&self) -> bool {
        matches!(self.phase, Phase::Yielded { .. })
            && self.px4.mode.is_some()
            && !self.px4.armed
            && self.px4.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
    }

    /// A MAVLink message from the PX4 link.
    pub fn on_mavlink(
        &mut self,
        now: Duration,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Vec<Output> {
        let mut out = Vec::new();
        if header.system_id != u32::from(self.cfg.px4_sysid)
            || header.component_id != AUTOPILOT_COMPONENT
        {
            self.counters.foreign_messages += 1;
            return out;
        }
        self.streams.on_message(msg.message_id());
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                if let Some(ev) = self.monitor.on_heartbeat(now) {
                    if matches!(ev, LinkEvent::Recovered { .. }) {
                        self.streams.reset();
                    }
                    out.push(Output::Event(Event::Px4Link(ev)));
                }
                self.px4.mode = Some(Px4Mode::from_custom_mode(hb.custom_mode));
                self.px4.armed = px4::is_armed(hb.base_mode);
                self.px4.system_status = Some(hb.system_status);
                self.check_control_taken(&mut out);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = NedPos::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                let vel = NedVel::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz));
                if pos.is_finite() && vel.is_finite() {
                    self.px4.position = Some((now, pos, vel));
                    self.link.on_position(now);
                }
            }
            MavMessage::EXTENDED_SYS_STATE(s) => self.px4.landed = Some(s.landed_state),
            MavMessage::SYS_STATUS(s) => self.battery_pct = s.battery_remaining,
            MavMessage::COMMAND_ACK(ack)
                if ack.target_system == 0 || ack.target_system == self.cfg.px4_sysid =>
            {
                if ack.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                    if let Some(ev) = self.streams.on_ack(now, ack) {
                        out.push(Output::Event(Event::Stream(ev)));
                    }
                } else if let Some(outcome) = self.commands.on_ack(now, ack) {
                    self.on_command_outcome(now, outcome, &mut out);
                }
            }
            _ => {}
        }
        out
    }

    /// Advances time: heartbeats, command retries, the state machine, the control loop and the
    /// setpoint for this tick.
    pub fn tick(&mut self, now: Duration) -> Vec<Output> {
        let mut out = Vec::new();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            out.push(Output::Mavlink(own_heartbeat()));
        }
        if let Some(ev) = self.monitor.poll(now) {
            out.push(Output::Event(Event::Px4Link(ev)));
            if !self.phase.in_control()
                && !matches!(
                    self.phase,
                    Phase::Landing | Phase::Landed | Phase::Yielded { .. }
                )
            {
                self.commands.cancel();
                self.set_phase(Phase::WaitPx4, &mut out);
            }
        }
        let (resend, outcome) = self.commands.poll(now);
        if let Some(cmd) = resend {
            out.push(Output::Mavlink(MavMessage::COMMAND_LONG(cmd)));
        }
        if let Some(outcome) = outcome {
            self.on_command_outcome(now, outcome, &mut out);
        }
        // Not in `Yielded`: the bridge sends PX4 no command once it has stopped commanding.
        if !matches!(self.phase, Phase::Yielded { .. }) {
            let (cmd, ev) = self.streams.poll(now);
            out.extend(cmd.map(|c| Output::Mavlink(MavMessage::COMMAND_LONG(c))));
            out.extend(ev.map(|e| Output::Event(Event::Stream(e))));
        }
        self.advance(now, &mut out);
        if now >= self.next_control {
            self.next_control = now + secs(1.0 / self.cfg.control.rate_hz);
            self.control_step(now, &mut out);
        }
        self.swarm_tick(now, &mut out);
        if let Some(sp) = self.setpoint(now) {
            self.counters.setpoints += 1;
            out.push(Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
                sp,
            )));
        }
        out
    }

    fn set_phase(&mut self, to: Phase, out: &mut Vec<Output>) {
        if to != self.phase {
            out.push(Output::Event(Event::Phase {
                from: self.phase.name(),
                to: to.name(),
            }));
            if let Phase::Yielded { reason } = &to {
                out.push(Output::Event(Event::Yielded {
                    reason: reason.clone(),
                }));
            }
            self.phase = to;
        }
    }

    fn position_valid(&self, now: Duration) -> Option<(NedPos, NedVel)> {
        let (at, p, v) = self.px4.position?;
        (now.saturating_sub(at) <= secs(self.cfg.px4.position_timeout_s)).then_some((p, v))
    }

    fn send_command(
        &mut self,
        now: Duration,
        command: MavCmd,
        params: [f32; 7],
        out: &mut Vec<Output>,
    ) {
        let cmd = self.commands.start(
            now,
            command_long(self.cfg.px4_sysid, AUTOPILOT_COMPONENT, command, params),
        );
        out.push(Output::Mavlink(MavMessage::COMMAND_LONG(cmd)));
    }

    fn request_offboard(&mut self, now: Duration, out: &mut Vec<Output>) {
        let params = set_mode_params(Px4Mode::OFFBOARD);
        self.send_command(now, MavCmd::MAV_CMD_DO_SET_MODE, params, out);
        self.set_phase(Phase::EnteringOffboard { since: now }, out);
    }

    /// NAV_LAND at the current position (PX4 reads NaN as "here").
    fn request_land(&mut self, now: Duration, out: &mut Vec<Output>) {
        let params = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
        self.send_command(now, MavCmd::MAV_CMD_NAV_LAND, params, out);
    }

    /// Someone else changed the mode or disarmed while we were flying: step back.
    fn check_control_taken(&mut self, out: &mut Vec<Output>) {
        let Some(mode) = self.px4.mode else { return };
        let why = if self.phase.in_control() && !self.px4.armed {
            Some("PX4 disarmed the vehicle".to_string())
        } else if self.phase.in_control() && !mode.is_offboard() {
            let failsafe = mode == Px4Mode::RTL
                || self.px4.system_status == Some(MavState::MAV_STATE_CRITICAL);
            Some(if failsafe {
                format!("PX4 left OFFBOARD for {mode} (failsafe); not taking control back")
            } else {
                format!(
                    "mode changed to {mode} by another controller (pilot or GCS); not taking control back"
                )
            })
        } else {
            None
        };
        if let Some(reason) = why {
            self.commands.cancel();
            self.command = None;
            self.set_phase(Phase::Yielded { reason }, out);
        }
    }

    fn on_command_outcome(
        &mut self,
        now: Duration,
        outcome: CommandOutcome,
        out: &mut Vec<Output>,
    ) {
        match outcome {
            CommandOutcome::Acked {
                command, result, ..
            } => {
                let accepted = result == MavResult::MAV_RESULT_ACCEPTED;
                if !accepted {
                    out.push(Output::Event(Event::CommandRejected {
                        command,
                        result: px4::result_name(result),
                    }));
                }
                match (&self.phase, command, accepted) {
                    (Phase::Arming, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, true) => {
                        self.request_offboard(now, out);
                    }
                    (Phase::Arming, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, false)
                    | (Phase::EnteringOffboard { .. }, MavCmd::MAV_CMD_DO_SET_MODE, false) => {
                        self.retry_at = Some(now + RETRY_AFTER_REJECT);
                    }
                    (Phase::Landing, MavCmd::MAV_CMD_NAV_LAND, false) => {
                        self.retry_at = Some(now + RETRY_AFTER_REJECT)
                    }
                    _ => {}
                }
            }
            CommandOutcome::TimedOut { command, attempts } => {
                out.push(Output::Event(Event::CommandTimedOut { command, attempts }));
                self.retry_at = Some(now);
            }
        }
    }

    fn advance(&mut self, now: Duration, out: &mut Vec<Output>) {
        let retry_due = self.retry_at.is_some_and(|t| now >= t);
        match self.phase.clone() {
            Phase::WaitPx4 => {
                if self.monitor.alive() {
                    self.set_phase(Phase::WaitPosition, out);
                }
            }
            Phase::WaitPosition => {
                if self.px4.armed
                    && self.px4.landed != Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
                {
                    self.set_phase(
                        Phase::Yielded {
                            reason: "vehicle already armed and flying under another controller"
                                .into(),
                        },
                        out,
                    );
                } else if self.position_valid(now).is_some() {
                    self.set_phase(Phase::Priming { since: now }, out);
                }
            }
            Phase::Priming { since } => {
                if self.position_valid(now).is_none() {
                    self.set_phase(Phase::WaitPosition, out);
                } else if now.saturating_sub(since) >= secs(self.cfg.control.prime_s)
                    && self.retry_at.is_none_or(|t| now >= t)
                {
                    self.retry_at = None;
                    self.send_command(
                        now,
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                        out,
                    );
                    self.set_phase(Phase::Arming, out);
                }
            }
            Phase::Arming => {
                if retry_due {
                    // Keep the stream going and ask again.
                    self.set_phase(
                        Phase::Priming {
                            since: now.saturating_sub(secs(self.cfg.control.prime_s)),
                        },
                        out,
                    );
                }
            }
            Phase::EnteringOffboard { since } => {
                let confirmed = self.px4.mode.is_some_and(|m| m.is_offboard()) && self.px4.armed;
                if confirmed && self.commands.pending().is_none() {
                    self.retry_at = None;
                    self.airborne_since = Some(now);
                    self.set_phase(Phase::Climbing, out);
                } else if !self.px4.armed && now.saturating_sub(since) > OFFBOARD_CONFIRM {
                    // PX4 disarmed on the ground before we got OFFBOARD (e.g. auto-disarm): start over.
                    self.set_phase(Phase::Priming { since: now }, out);
                } else if retry_due
                    || (now.saturating_sub(since) > OFFBOARD_CONFIRM
                        && self.commands.pending().is_none())
                {
                    self.retry_at = None;
                    self.request_offboard(now, out);
                }
            }
            Phase::Climbing => {
                if let Some((p, _)) = self.position_valid(now)
                    && (p.altitude() - self.cfg.transform.altitude()).abs() < ALTITUDE_TOLERANCE_M
                {
                    self.set_phase(Phase::Mission, out);
                }
            }
            Phase::Mission => {
                if let Some(reason) = self.mission_over(now) {
                    out.push(Output::Event(Event::MissionComplete { reason }));
                    self.command = None;
                    self.request_land(now, out);
                    self.set_phase(Phase::Landing, out);
                }
            }
            Phase::Landing => {
                if retry_due && self.commands.pending().is_none() {
                    self.retry_at = None;
                    self.request_land(now, out);
                }
                if !self.px4.armed
                    && self.px4.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
                {
                    self.set_phase(Phase::Landed, out);
                }
            }
            Phase::Landed | Phase::Yielded { .. } => {}
        }
    }

    /// Why the mission is over for this UAV, if it is.
    fn mission_over(&mut self, now: Duration) -> Option<&'static str> {
        if self
            .airborne_since
            .is_some_and(|t| now.saturating_sub(t) > secs(self.cfg.mission.timeout_s))
        {
            return Some("mission timeout");
        }
        self.at_goal_since?;
        let stale = secs(self.cfg.control.neighbor_timeout_s);
        let peers_done = self.cfg.peers.iter().all(|id| {
            self.neighbors
                .all(now)
                .find(|(s, _)| s.id == *id)
                .is_none_or(|(s, age)| age > stale || s.at_goal || !s.operational)
        });
        if !peers_done {
            self.all_done_since = None;
            return None;
        }
        let since = *self.all_done_since.get_or_insert(now);
        (now.saturating_sub(since) >= secs(self.cfg.mission.hold_s))
            .then_some("every UAV at its goal")
    }

    fn control_step(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Some((p_ned, v_ned)) = self.position_valid(now) else {
            return; // no fresh state: no output, so the setpoint stream stalls and PX4 fails safe
        };
        let t = self.cfg.transform;
        let pos = t.to_vmas(p_ned);
        let vel = t.vel_to_vmas(v_ned);
        let neighbors = self.neighbor_list(now);
        let g = self.guidance.eta();
        let goal = self.goal();
        let cmd_vmas = if self.phase == Phase::Mission && self.holding {
            VmasVel::ZERO
        } else if self.phase == Phase::Mission {
            self.counters.control_steps += 1;
            let params = ControlParams {
                v_max: g.v_max,
                alpha_safe: g.alpha_safe,
                alpha_avoid: g.alpha_avoid,
                uav_radius: self.cfg.mission.uav_radius,
                goal_radius: self.cfg.mission.goal_radius,
            };
            let t_vmas = now.as_secs_f64() / t.time_scale();
            // What the learned controller and the safety filter see of the others.
            let moving: Vec<Neighbor> = neighbors
                .iter()
                .map(|n| Neighbor {
                    pos: n.pos,
                    vel: n.vel,
                })
                .collect();
            let raw = match self.learned.as_mut() {
                Some(learned) => {
                    self.counters.policy_steps += 1;
                    match learned.command(
                        pos,
                        vel,
                        goal,
                        &moving,
                        &self.cfg.obstacles,
                        g.to_array(),
                    ) {
                        // The last stretch flown directly when the way is clear (terminal.rs).
                        Ok(v) => crate::terminal::approach(
                            pos,
                            goal,
                            &moving,
                            &self.cfg.obstacles,
                            g.alpha_safe,
                            g.v_max,
                            1.0 / (self.cfg.control.rate_hz * t.time_scale()),
                        )
                        .unwrap_or(v),
                        Err(e) => {
                            // Never a setpoint from a bad output: hold this step.
                            self.counters.policy_failures += 1;
                            out.push(Output::Event(Event::PolicyFailed {
                                reason: e.to_string(),
                            }));
                            VmasVel::ZERO
                        }
                    }
                }
                None => self.navigator.command(
                    t_vmas,
                    pos,
                    vel,
                    goal,
                    &neighbors,
                    &self.cfg.obstacles,
                    &params,
                    self.cfg.mission.bounds,
                ),
            };
            let ts = t.time_scale();
            let limits = SafetyLimits {
                v_max: g.v_max,
                alpha_safe: g.alpha_safe,
                bounds: self.cfg.mission.bounds,
                uav_radius: self.cfg.mission.uav_radius,
                brake_accel: self.cfg.control.brake_mps2 * ts * ts / t.scale(),
                reaction: self.cfg.control.reaction_s / ts,
                lag: self.cfg.control.velocity_lag_s / ts,
            };
            let (safe, iv) =
                safety::filter_tracking(pos, vel, raw, &moving, &self.cfg.obstacles, &limits);
            if iv != safety::Interventions::default() {
                self.counters.safety_interventions += 1;
            }
            let reached = pos.distance(goal) < self.cfg.mission.goal_radius;
            match (reached, self.at_goal_since) {
                (true, None) => {
                    self.at_goal_since = Some(now);
                    out.push(Output::Event(Event::GoalReached));
                }
                (false, Some(_)) if pos.distance(goal) > 2.0 * self.cfg.mission.goal_radius => {
                    self.at_goal_since = None
                }
                _ => {}
            }
            safe
        } else {
            VmasVel::ZERO
        };
        let mut v = t.vel_to_ned(cmd_vmas);
        v.down = self.vertical_speed(p_ned);
        if v.is_finite() {
            self.command = Some((now, v));
        } else {
            self.command = Some((now, NedVel::ZERO));
        }
    }

    fn vertical_speed(&self, p: NedPos) -> f64 {
        match self.phase {
            Phase::Climbing | Phase::Mission => {
                let err = p.altitude() - self.cfg.transform.altitude();
                (err * 1.0).clamp(-self.cfg.control.climb_mps, self.cfg.control.climb_mps)
            }
            _ => 0.0,
        }
    }

    fn neighbor_list(&self, now: Duration) -> Vec<NeighborInfo> {
        let stale = secs(self.cfg.control.neighbor_timeout_s);
        self.neighbors
            .all(now)
            // A fresh state (up to a control period or two old) is carried forward by its age; an
            // older one stays where it was last seen, and a silent peer is kept there as a static
            // obstacle: safer to avoid a ghost than to hit a wreck.
            .map(|(s, age)| {
                let holding = s.at_goal && s.vel().norm() < 0.2 * self.guidance.eta().v_max;
                if age > stale {
                    NeighborInfo {
                        pos: s.pos(),
                        vel: VmasVel::ZERO,
                        stationary: true,
                    }
                } else if age > FRESH {
                    NeighborInfo {
                        pos: s.pos(),
                        vel: s.vel(),
                        stationary: holding,
                    }
                } else {
                    let dt = age.as_secs_f64() / self.cfg.transform.time_scale();
                    NeighborInfo {
                        pos: s.pos().advanced(s.vel(), dt),
                        vel: s.vel(),
                        stationary: holding,
                    }
                }
            })
            .collect()
    }

    /// The setpoint due now, if the bridge is streaming and its loop is healthy.
    fn setpoint(&self, now: Duration) -> Option<SET_POSITION_TARGET_LOCAL_NED_DATA> {
        let streaming = matches!(
            self.phase,
            Phase::Priming { .. }
                | Phase::Arming
                | Phase::EnteringOffboard { .. }
                | Phase::Climbing
                | Phase::Mission
        );
        if !streaming {
            return None;
        }
        let (at, v) = self.command?;
        if now.saturating_sub(at) > secs(self.cfg.control.stall_s) {
            return None; // the loop stalled: stop commanding so PX4's offboard-loss failsafe acts
        }
        Some(velocity_setpoint(now, self.cfg.px4_sysid, v))
    }
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.max(0.0))
}

fn set_mode_params(mode: Px4Mode) -> [f32; 7] {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
    [
        f32::from(custom),
        f32::from(mode.main),
        f32::from(mode.sub),
        0.0,
        0.0,
        0.0,
        0.0,
    ]
}

/// The bridge's heartbeat: an onboard computer, not an autopilot.
pub fn own_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A velocity-only setpoint in `MAV_FRAME_LOCAL_NED`.
pub fn velocity_setpoint(
    now: Duration,
    target: u8,
    v: NedVel,
) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: now.as_millis() as u32,
        target_system: target,
        target_component: AUTOPILOT_COMPONENT,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: PositionTargetTypemask::from_bits_truncate(VELOCITY_ONLY_MASK),
        vx: v.north as f32,
        vy: v.east as f32,
        vz: v.down as f32,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests;

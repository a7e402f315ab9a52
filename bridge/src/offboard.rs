//! The bridge's sans-IO core: PX4 link state, the offboard state machine and the control loop.
//!
//! Inputs are PX4's MAVLink messages, neighbours' states, guidance and time; outputs are MAVLink
//! messages to send, the state to publish to the swarm, and events to log. The tokio shell calls
//! [`Bridge::tick`] at the setpoint rate; the core decides what is due.
//!
//! The phases, what moves the bridge between them and the authority rule are drawn once, as the
//! table the model check explores, in `docs/architecture.md` ("The offboard state machine").
//! In `Yielded` the bridge sends PX4 nothing but its heartbeat: no setpoint, no command. It never
//! re-arms and never asks for OFFBOARD again; flying that vehicle again is a new run. After a
//! landing of its own it is `Ready` again, and the next launch is a new sortie.

use crate::controller::{CircleObstacle, Gains};
use crate::escape::StallEscape;
use crate::guidance::GuidanceState;
use crate::learned::Learned;
use crate::navigator::Navigator;
use crate::streams::{StreamEvent, StreamTrimmer};
use crate::swarm::NeighborTable;
use laei_config::{Control, Guidance, Mission, Px4Link};
use laei_link::command::command_long;
use laei_link::monitor::{HeartbeatMonitor, LinkEvent};
use laei_link::px4::{self, Px4Mode};
use laei_proto::dialect::LaeiCheck;
use laei_transforms::{NedPos, NedVel, Transform, VmasPos};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message};
use std::time::Duration;

mod abort;
mod authority;
mod boot_clock;
mod command_slot;
mod control;
mod launch;
mod swarm_io;
pub use abort::Stop;
pub use authority::{Verdict, YieldReason, verdict};
pub use command_slot::{Busy, CommandSlot, Outcome as CommandOutcome};
pub use launch::{Checklist, Launch, check_names as launch_check_names};
pub use swarm_io::GuidanceEvent;

/// Velocity-only `SET_POSITION_TARGET_LOCAL_NED`: position, acceleration, yaw and yaw rate ignored.
pub const VELOCITY_ONLY_MASK: u16 = 0x0DC7;
/// Position-only `SET_POSITION_TARGET_LOCAL_NED`: velocity, acceleration, yaw and yaw rate ignored.
pub const POSITION_ONLY_MASK: u16 = 0x0DF8;

/// What the control step asks PX4 to fly until the next one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// A velocity (the mission, the climb, a zero on the ground).
    Velocity(NedVel),
    /// Hold this position (an operator's HOLD, a UAV marked failed).
    HoldAt(NedPos),
}
/// MAVLink component id of an onboard computer.
pub const ONBOARD_COMPONENT: u8 = 191;
const AUTOPILOT_COMPONENT: u8 = 1;
const RETRY_AFTER_REJECT: Duration = Duration::from_secs(2);

/// How the bridge knows the vehicle it is launching is armed by its ARM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ArmProof {
    /// Not known yet (an ARM in flight or unanswered).
    Unknown,
    /// PX4 acknowledged ARM (ACCEPTED) at `at`; no heartbeat has shown it armed yet.
    Acked { at: Duration },
    /// A heartbeat has shown the vehicle armed since the ARM.
    Seen,
}

/// Where the bridge is in its mission. The launch phases carry their launch: it exists exactly
/// while they last.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    WaitPx4,
    WaitPosition,
    /// On the ground, waiting for a launch; sends PX4 only its heartbeat.
    Ready,
    /// Launched: streaming setpoints before the (next) ARM.
    Priming {
        since: Duration,
        launch: Launch,
    },
    /// ARM sent at `since`, waiting for PX4's answer (or a heartbeat that shows it armed).
    Arming {
        since: Duration,
        launch: Launch,
    },
    /// Armed by this launch; OFFBOARD last asked for at `since`.
    EnteringOffboard {
        since: Duration,
        launch: Launch,
        proof: ArmProof,
    },
    /// A launch aborted on the ground (an operator's HOLD, LAND or RTL, or OFFBOARD refused):
    /// disarming what it armed, then `Ready`; `why` is reported then.
    Disarming {
        since: Duration,
        launch: Launch,
        proof: ArmProof,
        why: String,
        /// DISARM requests sent (each with its copies).
        disarms: u32,
    },
    /// In OFFBOARD since `since`, climbing to the mission altitude.
    Climbing {
        since: Duration,
    },
    Mission,
    /// NAV_LAND asked of PX4 while it was in mode `from` (the only mode beside AUTO.LAND it may
    /// be in now); asked again at `retry_at` after a refusal.
    Landing {
        retry_at: Option<Duration>,
        from: Option<Px4Mode>,
    },
    /// RTL asked of PX4 on an operator's command; yields once PX4 flies it.
    Returning,
    /// Landed and disarmed at `since` after a sortie of this bridge's; `Ready` again soon.
    Landed {
        since: Duration,
    },
    Yielded {
        reason: YieldReason,
    },
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::WaitPx4 => "wait_px4",
            Phase::WaitPosition => "wait_position",
            Phase::Ready => "ready",
            Phase::Priming { .. } => "priming",
            Phase::Arming { .. } => "arming",
            Phase::EnteringOffboard { .. } => "entering_offboard",
            Phase::Disarming { .. } => "disarming",
            Phase::Climbing { .. } => "climbing",
            Phase::Mission => "mission",
            Phase::Landing { .. } => "landing",
            Phase::Returning => "returning",
            Phase::Landed { .. } => "landed",
            Phase::Yielded { .. } => "yielded",
        }
    }

    /// Phases in which this bridge commands the vehicle in OFFBOARD.
    fn in_control(&self) -> bool {
        matches!(self, Phase::Climbing { .. } | Phase::Mission)
    }

    /// Phases in which the setpoint stream runs.
    fn streaming(&self) -> bool {
        matches!(
            self,
            Phase::Priming { .. }
                | Phase::Arming { .. }
                | Phase::EnteringOffboard { .. }
                | Phase::Disarming { .. }
                | Phase::Climbing { .. }
                | Phase::Mission
        )
    }

    /// Phases that began with this bridge's ARM and still have it streaming: a gap in the
    /// stream longer than PX4's offboard-loss time means PX4 has failed safe.
    fn armed_streaming(&self) -> bool {
        self.streaming() && !matches!(self, Phase::Priming { .. })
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
    /// A command in flight was retired unanswered for an operator's command (`by`).
    CommandSuperseded {
        command: MavCmd,
        by: &'static str,
    },
    /// The checks that block a launch changed (empty: go), with what differs when it is the
    /// fleet file.
    Blocking {
        checks: LaeiCheck,
        detail: Option<String>,
    },
    Yielded {
        reason: YieldReason,
    },
    /// A launch was accepted (`forced`: past checks an operator may override).
    LaunchAccepted {
        forced: bool,
    },
    /// A launch was refused: these checks fail.
    LaunchRefused {
        failed: LaeiCheck,
    },
    /// A launch ended before OFFBOARD; the bridge is ready again and needs a new launch.
    LaunchAbandoned {
        reason: String,
    },
    /// OFFBOARD held but the mission altitude was not reached within `climb_timeout_s`.
    ClimbTimedOut,
    /// PX4's STATUSTEXT.
    Px4Text {
        severity: MavSeverity,
        text: String,
    },
    GoalReached,
    /// The policy gave no usable action this step; the bridge holds.
    PolicyFailed {
        reason: String,
    },
    /// The learned controller stalled and the navigator flies the way out, or it has
    /// ([`crate::escape`]).
    Escape(crate::escape::Change),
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
    /// Launch by itself once the checklist is go, without an operator (`--auto-launch`: SITL,
    /// scripts, in-process simulations). At most one launch that reached ARM per run.
    pub auto_launch: bool,
    /// [`laei_config::Fleet::mission_hash`] of the fleet file, compared with the leader's.
    pub fleet_hash: u32,
    /// Whether the swarm link is signed (reported in the checklist).
    pub signed: bool,
    /// The fleet file's supervisor system ids (`[mothership]` primary, backup): only these lead.
    pub supervisors: Vec<u8>,
    /// `[swarm] clock_window_s` in signing-timestamp units.
    pub clock_window: u64,
}

/// What the bridge knows of its PX4.
#[derive(Debug, Clone, Default)]
pub struct Px4State {
    pub mode: Option<Px4Mode>,
    pub armed: bool,
    pub system_status: Option<MavState>,
    pub landed: Option<MavLandedState>,
    /// The last valid local position: when PX4 sent it (on the bridge's clock, from its
    /// `time_boot_ms`), position and velocity.
    pub position: Option<(Duration, NedPos, NedVel)>,
    /// PX4's pre-arm checks (SYS_STATUS health bit `MAV_SYS_STATUS_PREARM_CHECK`) and when
    /// SYS_STATUS last came.
    pub prearm: Option<(Duration, bool)>,
    /// PX4's last STATUSTEXT and when it came.
    pub text: Option<(Duration, String)>,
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
    /// Control steps the navigator flew to escape a stall of the learned controller.
    pub escape_steps: u64,
    pub policy_failures: u64,
    /// ARM requests sent in this run.
    pub arm_requests: u64,
    /// Sorties flown to a landing of this bridge's in this run.
    pub sorties: u64,
}

/// Test-only switches: the model check clones bridges, flies no controller (the authority rules
/// do not depend on it) and can re-introduce an old rule to show it finds the bug.
#[cfg(test)]
#[derive(Debug, Clone, Default)]
pub(crate) struct TestKnobs {
    /// No horizontal controller: the mission command is zero.
    pub no_controller: bool,
    /// The rule of issue 29's item 1, as the code had it: an unanswered ARM goes back to
    /// priming and ARMs again 2 s later.
    pub legacy_rearm_after_unanswered: bool,
}

#[derive(Debug)]
#[cfg_attr(test, derive(Clone))]
pub struct Bridge {
    cfg: BridgeConfig,
    phase: Phase,
    px4: Px4State,
    monitor: HeartbeatMonitor,
    commands: CommandSlot,
    /// When PX4's last heartbeat arrived (after the authority rule has judged it).
    heard_at: Option<Duration>,
    neighbors: NeighborTable,
    next_heartbeat: Duration,
    next_control: Duration,
    /// The last control output and when it was computed.
    command: Option<(Duration, Command)>,
    /// Where a hold in the air holds (latched when it began).
    hold_at: Option<NedPos>,
    at_goal_since: Option<Duration>,
    all_done_since: Option<Duration>,
    airborne_since: Option<Duration>,
    navigator: Navigator,
    /// When the learned controller has stalled, the navigator flies (`crate::escape`).
    escape: StallEscape,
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
    /// The blocking checks last logged (`None` before the first).
    blocking_logged: Option<LaeiCheck>,
    /// An automatic launch reached ARM in this run (there is never a second).
    auto_launch_used: bool,
    /// When `tick` last ran and when the last setpoint went out.
    last_tick: Option<Duration>,
    last_setpoint: Option<Duration>,
    boot_clock: boot_clock::BootClock,
    /// The answer to the last mission command, for its copies.
    last_command_result: laei_proto::dialect::LaeiAckResult,
    #[cfg(test)]
    pub(crate) knobs: TestKnobs,
}

impl Bridge {
    pub fn new(cfg: BridgeConfig) -> Self {
        let monitor = HeartbeatMonitor::new(secs(cfg.px4.heartbeat_timeout_s));
        let commands = CommandSlot::new(secs(cfg.px4.command_timeout_s), cfg.px4.command_attempts);
        let neighbors = NeighborTable::new(cfg.id).with_allowed(&cfg.peers);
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
        )
        .with_supervisors(&cfg.supervisors);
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
            heard_at: None,
            neighbors,
            next_heartbeat: Duration::ZERO,
            next_control: Duration::ZERO,
            command: None,
            hold_at: None,
            at_goal_since: None,
            all_done_since: None,
            airborne_since: None,
            navigator,
            escape: StallEscape::new(),
            learned: None,
            counters: Counters::default(),
            blocking_logged: None,
            auto_launch_used: false,
            last_tick: None,
            last_setpoint: None,
            boot_clock: boot_clock::BootClock::default(),
            last_command_result: laei_proto::dialect::LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED,
            #[cfg(test)]
            knobs: TestKnobs::default(),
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
    /// A sortie of this bridge's has ended landed and disarmed, and it is on the ground (landed
    /// or ready for the next).
    pub fn finished(&self) -> bool {
        self.counters.sorties > 0 && matches!(self.phase, Phase::Landed { .. } | Phase::Ready)
    }

    /// The reason, when the bridge has yielded.
    pub fn yield_reason(&self) -> Option<YieldReason> {
        match &self.phase {
            Phase::Yielded { reason } => Some(*reason),
            _ => None,
        }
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
    #[must_use]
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
        // Frames read after a stall of this loop describe a vehicle PX4 has already taken back.
        self.check_own_stall(now, &mut out);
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
                self.check_authority(now, &mut out);
                // Judged by the authority rule: a command may now be resent on its evidence.
                self.heard_at = Some(now);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = NedPos::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                let vel = NedVel::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz));
                if pos.is_finite() && vel.is_finite() {
                    let sent = self.boot_clock.sent_at(now, p.time_boot_ms);
                    self.px4.position = Some((sent, pos, vel));
                    self.link.on_position(now);
                }
            }
            MavMessage::EXTENDED_SYS_STATE(s) => self.px4.landed = Some(s.landed_state),
            MavMessage::SYS_STATUS(s) => {
                self.battery_pct = s.battery_remaining;
                let ok = s
                    .onboard_control_sensors_health
                    .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
                self.px4.prearm = Some((now, ok));
            }
            MavMessage::STATUSTEXT(t) => {
                let text = statustext(&t.text[..]);
                self.px4.text = Some((now, text.clone()));
                out.push(Output::Event(Event::Px4Text {
                    severity: t.severity,
                    text,
                }));
            }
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

    /// Advances time: first every reason to stop (its own stall, PX4's link, the setpoint gap),
    /// then heartbeats, command copies, the state machine, the control loop and the setpoint for
    /// this tick.
    #[must_use]
    pub fn tick(&mut self, now: Duration) -> Vec<Output> {
        let mut out = Vec::new();
        self.check_own_stall(now, &mut out);
        self.last_tick = Some(now);
        if let Some(ev) = self.monitor.poll(now) {
            out.push(Output::Event(Event::Px4Link(ev)));
            self.on_px4_link_lost(&mut out);
        }
        self.check_setpoint_gap(now, &mut out);
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            out.push(Output::Mavlink(own_heartbeat()));
        }
        // Yielded: no command, no copy of one in flight, no stream muting.
        if !matches!(self.phase, Phase::Yielded { .. }) {
            let (copy, outcome) = self.commands.poll(now, self.heard_at);
            if let Some(cmd) = copy {
                out.push(Output::Mavlink(MavMessage::COMMAND_LONG(cmd)));
            }
            if let Some(outcome) = outcome {
                self.on_command_outcome(now, outcome, &mut out);
            }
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
            self.last_setpoint = Some(now);
            out.push(Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
                sp,
            )));
        }
        out
    }

    fn set_phase(&mut self, to: Phase, out: &mut Vec<Output>) {
        if to != self.phase {
            if to.name() != self.phase.name() {
                out.push(Output::Event(Event::Phase {
                    from: self.phase.name(),
                    to: to.name(),
                }));
            }
            if let Phase::Yielded { reason } = &to {
                out.push(Output::Event(Event::Yielded { reason: *reason }));
            }
            self.phase = to;
        }
    }

    fn position_valid(&self, now: Duration) -> Option<(NedPos, NedVel)> {
        let (at, p, v) = self.px4.position?;
        (now.saturating_sub(at) <= secs(self.cfg.px4.position_timeout_s)).then_some((p, v))
    }

    /// Sends `command` unless another is in flight (then it is not sent: the caller's phase asks
    /// again on a later tick). Returns whether it went out.
    fn send_command(
        &mut self,
        now: Duration,
        command: MavCmd,
        params: [f32; 7],
        out: &mut Vec<Output>,
    ) -> bool {
        let cmd = command_long(self.cfg.px4_sysid, AUTOPILOT_COMPONENT, command, params);
        match self.commands.start(now, cmd, None) {
            Ok(cmd) => {
                out.push(Output::Mavlink(MavMessage::COMMAND_LONG(cmd)));
                true
            }
            Err(_) => false,
        }
    }

    /// NAV_LAND at the current position (PX4 reads NaN as "here").
    fn request_land(&mut self, now: Duration, out: &mut Vec<Output>) {
        let params = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
        if !self.send_command(now, MavCmd::MAV_CMD_NAV_LAND, params, out) {
            // Asked again as soon as the slot is free.
            if let Phase::Landing { retry_at, .. } = &mut self.phase {
                *retry_at = Some(now);
            }
        }
    }

    fn on_command_outcome(
        &mut self,
        now: Duration,
        outcome: CommandOutcome,
        out: &mut Vec<Output>,
    ) {
        let command = outcome.command();
        let result = outcome.result();
        match outcome {
            CommandOutcome::Answered { result, .. } if result != MavResult::MAV_RESULT_ACCEPTED => {
                out.push(Output::Event(Event::CommandRejected {
                    command,
                    result: px4::result_name(result),
                }));
            }
            CommandOutcome::TimedOut { copies, .. } => {
                out.push(Output::Event(Event::CommandTimedOut {
                    command,
                    attempts: copies,
                }));
            }
            CommandOutcome::Answered { .. } => {}
        }
        let accepted = result == Some(MavResult::MAV_RESULT_ACCEPTED);
        match (&mut self.phase, command) {
            (Phase::Arming { .. }, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                self.on_arm_answer(now, result, out)
            }
            (Phase::Disarming { proof, why, .. }, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
                if *proof == ArmProof::Unknown && result.is_some() =>
            {
                if accepted {
                    // The launch's ARM, answered after the abort: the vehicle is armed.
                    *proof = ArmProof::Acked { at: now };
                } else {
                    // Refused: nothing was armed, the abort is done.
                    let why = why.clone();
                    self.abandon_launch(why, out);
                }
            }
            (Phase::EnteringOffboard { .. }, MavCmd::MAV_CMD_DO_SET_MODE) if !accepted => {
                self.on_offboard_refused(now, result)
            }
            (Phase::Landing { retry_at, .. }, MavCmd::MAV_CMD_NAV_LAND) if !accepted => {
                *retry_at = Some(now + RETRY_AFTER_REJECT)
            }
            (Phase::Returning, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH) => {
                // Accepted or not, the bridge has stopped streaming: PX4 flies home either way
                // (its offboard-loss failsafe is RTL by default).
                self.yield_control(YieldReason::OperatorRtl, out);
            }
            _ => {}
        }
    }

    fn advance(&mut self, now: Duration, out: &mut Vec<Output>) {
        match self.phase.clone() {
            Phase::WaitPx4 => {
                if self.monitor.alive() {
                    self.set_phase(Phase::WaitPosition, out);
                }
            }
            Phase::WaitPosition => {
                if self.position_valid(now).is_some() {
                    self.set_phase(Phase::Ready, out);
                }
            }
            Phase::Ready => self.advance_ready(now, out),
            Phase::Priming { since, .. } => self.advance_priming(now, since, out),
            Phase::Arming { since, .. } => self.advance_arming(now, since, out),
            Phase::EnteringOffboard { .. } => self.advance_entering_offboard(now, out),
            Phase::Disarming { .. } => self.advance_disarming(now, out),
            Phase::Climbing { since } => {
                if let Some((p, _)) = self.position_valid(now)
                    && (p.altitude() - self.cfg.transform.altitude()).abs()
                        < control::ALTITUDE_TOLERANCE_M
                {
                    self.set_phase(Phase::Mission, out);
                } else if now.saturating_sub(since) > secs(self.cfg.control.climb_timeout_s) {
                    out.push(Output::Event(Event::ClimbTimedOut));
                    self.land(now, out);
                }
            }
            Phase::Mission => {
                if let Some(reason) = self.mission_over(now) {
                    out.push(Output::Event(Event::MissionComplete { reason }));
                    self.land(now, out);
                }
            }
            Phase::Landing { retry_at, from } => {
                if !self.px4.armed && self.on_ground() {
                    self.sortie_landed(now, out);
                } else if retry_at.is_some_and(|t| now >= t) && self.commands.in_flight().is_none()
                {
                    self.set_phase(
                        Phase::Landing {
                            retry_at: None,
                            from,
                        },
                        out,
                    );
                    self.request_land(now, out);
                }
            }
            Phase::Landed { since } => {
                // The next launch is a new sortie: ready again once the vehicle has settled.
                if now.saturating_sub(since) >= LANDED_SETTLE
                    && !self.px4.armed
                    && self.on_ground()
                    && self.position_valid(now).is_some()
                {
                    self.set_phase(Phase::Ready, out);
                }
            }
            Phase::Returning | Phase::Yielded { .. } => {}
        }
        if matches!(self.phase, Phase::Ready) {
            self.log_blocking(now, out);
        }
    }

    /// Landing, from PX4's mode now.
    fn landing_phase(&self) -> Phase {
        Phase::Landing {
            retry_at: None,
            from: self.px4.mode,
        }
    }

    /// Stops the mission and asks PX4 to land here.
    fn land(&mut self, now: Duration, out: &mut Vec<Output>) {
        self.command = None;
        self.set_phase(self.landing_phase(), out);
        self.request_land(now, out);
    }

    /// PX4 has landed and disarmed the vehicle it was asked to land: the sortie is over.
    fn sortie_landed(&mut self, now: Duration, out: &mut Vec<Output>) {
        self.counters.sorties += 1;
        self.commands.supersede();
        self.set_phase(Phase::Landed { since: now }, out);
    }

    /// Forgets the last sortie's progress: a launch begins a new one.
    fn new_sortie(&mut self) {
        self.at_goal_since = None;
        self.all_done_since = None;
        self.airborne_since = None;
        self.command = None;
        self.last_setpoint = None;
        self.escape = StallEscape::new();
    }

    /// Logs the checks that block a launch whenever they change.
    fn log_blocking(&mut self, now: Duration, out: &mut Vec<Output>) {
        let checks = self.checklist(now).blocking(self.cfg.auto_launch, false);
        if self.blocking_logged == Some(checks) {
            return;
        }
        self.blocking_logged = Some(checks);
        let detail = checks
            .contains(LaeiCheck::LAEI_CHECK_FLEET_MATCH)
            .then(|| {
                let theirs = self.guidance.leader_fleet_hash(now).unwrap_or(0);
                format!(
                    "this UAV's fleet file hashes to {:08x}, the leader's to {theirs:08x}: copy the leader's fleet.toml to this board",
                    self.cfg.fleet_hash
                )
            });
        out.push(Output::Event(Event::Blocking { checks, detail }));
    }
}

/// How long a landed vehicle rests in `Landed` before the bridge reports it ready again.
const LANDED_SETTLE: Duration = Duration::from_secs(2);

pub(crate) fn secs(s: f64) -> Duration {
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

/// A STATUSTEXT's text: up to its first NUL, trailing whitespace (PX4 pads with a tab) trimmed.
fn statustext(raw: &[u8]) -> String {
    let end = raw.iter().position(|b| *b == 0).unwrap_or(raw.len());
    String::from_utf8_lossy(&raw[..end]).trim_end().to_string()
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

/// A `SET_POSITION_TARGET_LOCAL_NED` in `MAV_FRAME_LOCAL_NED` with `mask`, nothing set yet.
fn setpoint_frame(now: Duration, target: u8, mask: u16) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: now.as_millis() as u32,
        target_system: target,
        target_component: AUTOPILOT_COMPONENT,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: PositionTargetTypemask::from_bits_truncate(mask),
        ..Default::default()
    }
}

/// A position-only setpoint in `MAV_FRAME_LOCAL_NED`: PX4 holds `p`.
pub fn position_setpoint(
    now: Duration,
    target: u8,
    p: NedPos,
) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: p.north as f32,
        y: p.east as f32,
        z: p.down as f32,
        ..setpoint_frame(now, target, POSITION_ONLY_MASK)
    }
}

/// A velocity-only setpoint in `MAV_FRAME_LOCAL_NED`.
pub fn velocity_setpoint(
    now: Duration,
    target: u8,
    v: NedVel,
) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: v.north as f32,
        vy: v.east as f32,
        vz: v.down as f32,
        ..setpoint_frame(now, target, VELOCITY_ONLY_MASK)
    }
}

#[cfg(test)]
mod tests;

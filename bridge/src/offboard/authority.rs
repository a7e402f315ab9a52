//! When the bridge has lost the vehicle for good: control it was given ends, and never comes
//! back by itself. The rule is one pure function, [`verdict`], of the phase and what PX4 last
//! reported; it fails closed: a piece of state it needs and does not have ends the launch or the
//! flight, it never skips the check.
//!
//! * Before the vehicle was armed by this launch (`Priming`, after the LAUNCH): PX4's mode must
//!   stay the one it was in when the launch began and the vehicle disarmed, else the launch is
//!   abandoned (back to `Ready`, nothing armed).
//! * From the first ARM on, each of these ends in [`Phase::Yielded`]:
//!   * a disarm the bridge did not ask for ([`YieldReason::OutsideDisarm`]);
//!   * a mode the bridge did not ask for: until OFFBOARD shows, anything but the launch's mode
//!     or OFFBOARD; from then on, anything but OFFBOARD; while landing, anything but AUTO.LAND or
//!     the mode it was asked to land from; while returning, anything but OFFBOARD or AUTO.RTL ([`YieldReason::Failsafe`]
//!     or [`YieldReason::ModeChanged`]);
//!   * PX4's heartbeats stopping while the bridge commands it ([`YieldReason::Px4LinkLost`]);
//!   * this loop itself not running, or the setpoint stream not going out, for 90 % of PX4's
//!     offboard-loss time (`[px4] offboard_loss_s`, PX4's `COM_OF_LOSS_T`): PX4 has failed safe,
//!     or is about to, whatever stale frames read after the stall say ([`YieldReason::OwnStall`],
//!     [`YieldReason::NoPosition`]). Real PX4 puts a vehicle back in OFFBOARD by itself when
//!     setpoints resume after its offboard-loss RTL, so resuming would take the vehicle back from
//!     PX4's failsafe.
//!
//! In `Yielded` the bridge sends PX4 its heartbeat only: no setpoint and no command, not even a
//! retry of one in flight.

use super::{ArmProof, Bridge, Output, Phase, Px4State, secs};
use laei_link::px4::Px4Mode;
use laei_proto::dialect::LaeiYieldReason;
use mavlink::dialects::common::{MavCmd, MavLandedState, MavState};
use std::time::Duration;

/// Share of `offboard_loss_s` after which a gap in the stream counts as lost: PX4 measures the
/// gap on its own clock, and the link adds its jitter.
const LOSS_SHARE: f64 = 0.9;
/// A heartbeat this long after PX4's ARM ACK was sent after the vehicle armed.
pub(super) const DISARM_AFTER_ACK: Duration = Duration::from_millis(250);

/// Why the bridge gave up control for the rest of its run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum YieldReason {
    /// PX4 left the mode the bridge flew in for a failsafe (`mode`: where it went).
    Failsafe { mode: Px4Mode },
    /// A pilot or a ground station changed PX4's mode to `mode`.
    ModeChanged { mode: Px4Mode },
    /// The vehicle was disarmed, and not by this bridge.
    OutsideDisarm,
    /// PX4's heartbeats stopped while the bridge commanded it.
    Px4LinkLost,
    /// The bridge's own loop did not run for `silent_for`, more than PX4's offboard-loss time.
    OwnStall { silent_for: Duration },
    /// The loop ran but had no fresh local position to command from, for `silent_for`.
    NoPosition { silent_for: Duration },
    /// The operator sent the vehicle home.
    OperatorRtl,
    /// The vehicle was armed and flying under another controller when the bridge found it.
    AlreadyFlying,
    /// What PX4 reports lacked a piece the authority rule needs (`what`): the bridge cannot
    /// tell who flies the vehicle, so it does not.
    Unknown { what: &'static str },
}

impl YieldReason {
    /// The reason as `LAEI_UAV_STATE.yield_reason` carries it.
    pub fn wire(&self) -> LaeiYieldReason {
        use LaeiYieldReason::*;
        match self {
            YieldReason::Failsafe { .. } => LAEI_YIELD_REASON_FAILSAFE,
            YieldReason::ModeChanged { .. } => LAEI_YIELD_REASON_MODE_CHANGED,
            YieldReason::OutsideDisarm => LAEI_YIELD_REASON_OUTSIDE_DISARM,
            YieldReason::Px4LinkLost => LAEI_YIELD_REASON_PX4_LINK_LOST,
            YieldReason::OwnStall { .. } | YieldReason::NoPosition { .. } => {
                LAEI_YIELD_REASON_OWN_STALL
            }
            YieldReason::OperatorRtl => LAEI_YIELD_REASON_OPERATOR_RTL,
            YieldReason::AlreadyFlying => LAEI_YIELD_REASON_ALREADY_FLYING,
            YieldReason::Unknown { .. } => LAEI_YIELD_REASON_UNKNOWN,
        }
    }

    /// Whether the swarm should see this UAV as lost to the mission (LAEI_UAV_FLAGS_FAILSAFE):
    /// every reason but the operator's own RTL.
    pub fn is_failsafe(&self) -> bool {
        !matches!(self, YieldReason::OperatorRtl)
    }
}

impl std::fmt::Display for YieldReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            YieldReason::Failsafe { mode } => {
                write!(f, "PX4 left OFFBOARD for {mode} (failsafe); not taking control back")
            }
            YieldReason::ModeChanged { mode } => write!(
                f,
                "mode changed to {mode} by another controller (pilot or GCS); not taking control back"
            ),
            YieldReason::OutsideDisarm => f.write_str(
                "the vehicle was disarmed by someone else (pilot, GCS or PX4); never re-arming",
            ),
            YieldReason::Px4LinkLost => f.write_str(
                "PX4 link lost while in control; PX4's offboard-loss failsafe decides, control is not taken back",
            ),
            YieldReason::OwnStall { silent_for } => write!(
                f,
                "the bridge's loop stalled for {:.2} s, past PX4's offboard-loss time: PX4 has failed safe; never resuming",
                silent_for.as_secs_f64()
            ),
            YieldReason::NoPosition { silent_for } => write!(
                f,
                "no setpoint for {:.2} s without a fresh local position, past PX4's offboard-loss time: PX4 has failed safe; never resuming",
                silent_for.as_secs_f64()
            ),
            YieldReason::OperatorRtl => f.write_str("operator RTL: PX4 flies home"),
            YieldReason::AlreadyFlying => {
                f.write_str("vehicle already armed and flying under another controller")
            }
            YieldReason::Unknown { what } => write!(
                f,
                "PX4's {what} is unknown, so who flies the vehicle is unknown; not commanding it"
            ),
        }
    }
}

/// What the authority rule says of the phase, given what PX4 reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// The bridge keeps the authority the phase has.
    Keep,
    /// Before anything was armed by this launch: end it, back to `Ready` (the reason).
    Abandon(String),
    /// Control ends for the rest of the run.
    Yield(YieldReason),
}

/// The authority rule: what the bridge may go on doing in `phase`, given PX4's last report.
/// Pure; every phase that commands the vehicle needs PX4's mode, and its landed state where a
/// disarm's meaning depends on it, and fails closed without them.
pub fn verdict(phase: &Phase, px4: &Px4State, now: Duration) -> Verdict {
    let armed = px4.armed;
    let on_ground = px4.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND);
    let unknown = |what| Verdict::Yield(YieldReason::Unknown { what });
    match phase {
        Phase::WaitPx4 | Phase::Yielded { .. } => Verdict::Keep,
        // Armed and in the air (or in an unknown landed state), and not by this bridge.
        Phase::WaitPosition | Phase::Ready | Phase::Landed { .. } if armed && !on_ground => {
            Verdict::Yield(YieldReason::AlreadyFlying)
        }
        Phase::WaitPosition | Phase::Ready | Phase::Landed { .. } => Verdict::Keep,
        Phase::Priming { launch, .. } => {
            let Some(mode) = px4.mode else {
                return Verdict::Abandon("PX4's mode is unknown".into());
            };
            if armed {
                Verdict::Abandon("the vehicle was armed by someone else".into())
            } else if mode != launch.mode {
                Verdict::Abandon(format!(
                    "PX4's mode changed to {mode} during the launch (pilot or GCS)"
                ))
            } else {
                Verdict::Keep
            }
        }
        Phase::Arming { launch, .. } => {
            let Some(mode) = px4.mode else {
                return unknown("mode");
            };
            if mode != launch.mode {
                // The ARM in flight may arm the vehicle in the pilot's mode: it is theirs.
                Verdict::Yield(classify(px4, mode))
            } else {
                Verdict::Keep
            }
        }
        Phase::EnteringOffboard { launch, proof, .. } | Phase::Disarming { launch, proof, .. } => {
            let Some(mode) = px4.mode else {
                return unknown("mode");
            };
            let disarming = matches!(phase, Phase::Disarming { .. });
            // PX4 acknowledges ARM once the vehicle is armed: a heartbeat that says disarmed
            // well after that ACK is a disarm, even if no heartbeat in between said armed.
            let was_armed = match proof {
                ArmProof::Seen => true,
                ArmProof::Acked { at } => now.saturating_sub(*at) >= DISARM_AFTER_ACK,
                ArmProof::Unknown => false,
            };
            let allowed = (mode.is_offboard() && launch.offboards > 0)
                || (!launch.seen_offboard && mode == launch.mode);
            if !armed && was_armed && !disarming {
                Verdict::Yield(YieldReason::OutsideDisarm)
            } else if !allowed {
                Verdict::Yield(classify(px4, mode))
            } else {
                Verdict::Keep
            }
        }
        Phase::Climbing { .. } | Phase::Mission => {
            let Some(mode) = px4.mode else {
                return unknown("mode");
            };
            if !armed {
                Verdict::Yield(YieldReason::OutsideDisarm)
            } else if !mode.is_offboard() {
                Verdict::Yield(classify(px4, mode))
            } else {
                Verdict::Keep
            }
        }
        // Landing ends in PX4's own disarm on the ground (see `advance`); in the air a disarm is
        // someone else's, and so is any mode but the one asked for.
        Phase::Landing { from, .. } => {
            let Some(mode) = px4.mode else {
                return unknown("mode");
            };
            if !armed && !on_ground {
                Verdict::Yield(YieldReason::OutsideDisarm)
            } else if armed && !(mode == Px4Mode::LAND || Some(mode) == *from) {
                Verdict::Yield(classify(px4, mode))
            } else {
                Verdict::Keep
            }
        }
        Phase::Returning => {
            let Some(mode) = px4.mode else {
                return unknown("mode");
            };
            if mode == Px4Mode::RTL {
                Verdict::Yield(YieldReason::OperatorRtl)
            } else if !armed {
                // Before PX4 shows RTL, no disarm is PX4's own.
                Verdict::Yield(YieldReason::OutsideDisarm)
            } else if armed && !mode.is_offboard() {
                Verdict::Yield(classify(px4, mode))
            } else {
                Verdict::Keep
            }
        }
    }
}

/// A mode change the bridge did not ask for: PX4's failsafe, or someone else's choice.
fn classify(px4: &Px4State, mode: Px4Mode) -> YieldReason {
    let critical = matches!(
        px4.system_status,
        Some(MavState::MAV_STATE_CRITICAL | MavState::MAV_STATE_EMERGENCY)
    );
    if critical || mode == Px4Mode::RTL || mode == Px4Mode::LAND {
        YieldReason::Failsafe { mode }
    } else {
        YieldReason::ModeChanged { mode }
    }
}

impl Bridge {
    /// A command in flight whose effect the heartbeat shows is done: no copy of it goes out.
    fn answered_by_heartbeat(&mut self) {
        let (armed, mode) = (self.px4.armed, self.px4.mode);
        let done = match self.commands.in_flight() {
            Some(MavCmd::MAV_CMD_DO_SET_MODE) => mode.is_some_and(|m| m.is_offboard()),
            Some(MavCmd::MAV_CMD_NAV_LAND) => {
                mode == Some(Px4Mode::LAND) || (!armed && self.on_ground())
            }
            Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                matches!(self.phase, Phase::Disarming { .. }) && !armed
            }
            _ => false,
        };
        if done {
            self.commands.supersede();
        }
    }

    /// Ends control for the rest of the run.
    pub(super) fn yield_control(&mut self, reason: YieldReason, out: &mut Vec<Output>) {
        self.commands.supersede();
        self.command = None;
        self.set_phase(Phase::Yielded { reason }, out);
    }

    fn lost_after(&self) -> Duration {
        secs(self.cfg.px4.offboard_loss_s * LOSS_SHARE)
    }

    /// The loop did not run for PX4's offboard-loss time while it streamed to an armed vehicle.
    pub(super) fn check_own_stall(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Some(last) = self.last_tick else { return };
        let silent_for = now.saturating_sub(last);
        if self.phase.armed_streaming() && silent_for > self.lost_after() {
            self.yield_control(YieldReason::OwnStall { silent_for }, out);
        }
    }

    /// The loop runs but sent no setpoint (no fresh position) for PX4's offboard-loss time.
    pub(super) fn check_setpoint_gap(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Some(last) = self.last_setpoint else {
            return;
        };
        let silent_for = now.saturating_sub(last);
        if self.phase.armed_streaming() && silent_for > self.lost_after() {
            self.yield_control(YieldReason::NoPosition { silent_for }, out);
        }
    }

    /// PX4's heartbeats stopped.
    pub(super) fn on_px4_link_lost(&mut self, out: &mut Vec<Output>) {
        match self.phase {
            Phase::WaitPosition | Phase::Ready | Phase::Landed { .. } => {
                self.commands.supersede();
                self.set_phase(Phase::WaitPx4, out);
            }
            Phase::Priming { .. } => {
                self.abandon_launch("the PX4 link was lost before ARM".into(), out);
                self.set_phase(Phase::WaitPx4, out);
            }
            Phase::Arming { .. }
            | Phase::EnteringOffboard { .. }
            | Phase::Disarming { .. }
            | Phase::Climbing { .. }
            | Phase::Mission => self.yield_control(YieldReason::Px4LinkLost, out),
            // PX4 flies what it was asked for (land, RTL); nothing is commanded meanwhile.
            Phase::WaitPx4 | Phase::Landing { .. } | Phase::Returning | Phase::Yielded { .. } => {}
        }
    }

    /// A heartbeat arrived: what it shows is noted in the phase, then the authority rule runs.
    pub(super) fn check_authority(&mut self, now: Duration, out: &mut Vec<Output>) {
        let (armed, mode) = (self.px4.armed, self.px4.mode);
        match &mut self.phase {
            Phase::Arming { launch, .. }
            | Phase::EnteringOffboard { launch, .. }
            | Phase::Disarming { launch, .. } => {
                launch.seen_offboard |=
                    mode.is_some_and(|m| m.is_offboard()) && launch.offboards > 0;
            }
            _ => {}
        }
        // An aborted launch whose vehicle a heartbeat shows disarmed, after it was armed, is
        // done (by our DISARM or anyone's): an ARM after that is someone else's.
        if let Phase::Disarming { proof, why, .. } = &self.phase
            && !armed
            && match proof {
                ArmProof::Seen => true,
                ArmProof::Acked { at } => now.saturating_sub(*at) >= DISARM_AFTER_ACK,
                ArmProof::Unknown => false,
            }
        {
            let why = why.clone();
            return self.abandon_launch(why, out);
        }
        if let Phase::EnteringOffboard { proof, .. } | Phase::Disarming { proof, .. } =
            &mut self.phase
            && armed
        {
            *proof = ArmProof::Seen;
        }
        // Once PX4 shows AUTO.LAND, the mode it was asked to land from is someone else's.
        if let Phase::Landing { from, .. } = &mut self.phase
            && mode == Some(Px4Mode::LAND)
        {
            *from = None;
        }
        let verdict = verdict(&self.phase, &self.px4, now);
        self.answered_by_heartbeat();
        // An ARM in flight answered by a heartbeat: armed from now on, so that a disarm shown
        // by the next one is an outside disarm.
        if verdict == Verdict::Keep && armed && matches!(self.phase, Phase::Arming { .. }) {
            self.armed_by_launch(now, ArmProof::Seen, out);
            return;
        }
        // PX4 has landed and disarmed the vehicle it was asked to land: the sortie is over.
        if verdict == Verdict::Keep
            && !armed
            && self.on_ground()
            && matches!(self.phase, Phase::Landing { .. })
        {
            return self.sortie_landed(now, out);
        }
        match verdict {
            Verdict::Keep => {}
            Verdict::Abandon(why) => self.abandon_launch(why, out),
            Verdict::Yield(reason) => self.yield_control(reason, out),
        }
    }
}

//! When the bridge has lost the vehicle for good: control it was given ends, and never comes
//! back by itself.
//!
//! From the first ARM of a launch on, each of these ends in [`Phase::Yielded`]:
//! * a disarm the bridge did not ask for, in any phase ([`YieldReason::OutsideDisarm`]);
//! * a mode the bridge did not ask for: before OFFBOARD took, anything but the mode PX4 was in at
//!   the first ARM or OFFBOARD; from then on, anything but OFFBOARD; while landing, anything but
//!   OFFBOARD or AUTO.LAND; while returning, anything but OFFBOARD or AUTO.RTL
//!   ([`YieldReason::Failsafe`] or [`YieldReason::ModeChanged`]);
//! * PX4's heartbeats stopping while the bridge commands it ([`YieldReason::Px4LinkLost`]);
//! * this loop itself not running, or the setpoint stream not going out, for 90 % of PX4's
//!   offboard-loss time (`[px4] offboard_loss_s`, PX4's `COM_OF_LOSS_T`): PX4 has failed safe, or
//!   is about to, whatever stale frames read after the stall say ([`YieldReason::OwnStall`],
//!   [`YieldReason::NoPosition`]). Real PX4 puts a vehicle back in OFFBOARD by itself when
//!   setpoints resume after its offboard-loss RTL, so resuming would take the vehicle back from
//!   PX4's failsafe.
//!
//! In `Yielded` the bridge sends PX4 its heartbeat only: no setpoint and no command, not even a
//! retry of one in flight.

use super::{Bridge, Output, Phase, secs};
use laei_link::px4::Px4Mode;
use laei_proto::dialect::LaeiYieldReason;
use mavlink::dialects::common::{MavLandedState, MavState};
use std::time::Duration;

/// Share of `offboard_loss_s` after which a gap in the stream counts as lost: PX4 measures the
/// gap on its own clock, and the link adds its jitter.
const LOSS_SHARE: f64 = 0.9;
/// A heartbeat this long after PX4's ARM ACK was sent after the vehicle armed.
const DISARM_AFTER_ACK: Duration = Duration::from_millis(250);

/// Why the bridge gave up control for the rest of its run.
#[derive(Debug, Clone, Copy, PartialEq)]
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
        }
    }
}

impl Bridge {
    /// Ends control for the rest of the run.
    pub(super) fn yield_control(&mut self, reason: YieldReason, out: &mut Vec<Output>) {
        self.commands.cancel();
        self.command = None;
        self.launch = None;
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
            Phase::WaitPosition | Phase::Ready => {
                self.commands.cancel();
                self.set_phase(Phase::WaitPx4, out);
            }
            Phase::Priming { .. } => {
                self.abandon_launch("the PX4 link was lost before ARM".into(), out);
                self.set_phase(Phase::WaitPx4, out);
            }
            Phase::Arming { .. }
            | Phase::EnteringOffboard { .. }
            | Phase::Climbing { .. }
            | Phase::Mission => self.yield_control(YieldReason::Px4LinkLost, out),
            // PX4 flies what it was asked for (land, RTL); nothing is commanded meanwhile.
            Phase::WaitPx4
            | Phase::Landing
            | Phase::Returning
            | Phase::Landed
            | Phase::Yielded { .. } => {}
        }
    }

    /// A heartbeat arrived: a disarm or mode change the bridge did not ask for ends its control.
    pub(super) fn check_authority(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Some(mode) = self.px4.mode else { return };
        let armed = self.px4.armed;
        let on_ground = self.px4.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        let yielded = match self.phase {
            Phase::Arming { .. } | Phase::EnteringOffboard { .. } => {
                let entering = matches!(self.phase, Phase::EnteringOffboard { .. });
                let Some(launch) = self.launch.as_mut() else {
                    return;
                };
                let Some(launch_mode) = launch.launch_mode else {
                    return;
                };
                launch.seen_armed |= armed;
                launch.seen_offboard |= mode.is_offboard() && entering;
                // PX4 acknowledges ARM once the vehicle is armed: a heartbeat that says disarmed
                // well after that ACK is a disarm, even if no heartbeat in between said armed.
                let disarmed_after_ack = launch
                    .arm_accepted_at
                    .is_some_and(|t| now.saturating_sub(t) >= DISARM_AFTER_ACK);
                // Until OFFBOARD takes the vehicle stays in the mode it was in at the first ARM.
                let allowed = if entering {
                    mode.is_offboard() || (!launch.seen_offboard && mode == launch_mode)
                } else {
                    mode == launch_mode
                };
                if !armed && (launch.seen_armed || disarmed_after_ack) {
                    Some(YieldReason::OutsideDisarm)
                } else if !allowed {
                    Some(self.classify(mode))
                } else {
                    None
                }
            }
            Phase::Climbing { .. } | Phase::Mission if !armed => Some(YieldReason::OutsideDisarm),
            Phase::Climbing { .. } | Phase::Mission if !mode.is_offboard() => {
                Some(self.classify(mode))
            }
            // Landing ends in PX4's own disarm on the ground (see `advance`); in the air a disarm
            // is someone else's, and so is any mode but the one asked for.
            Phase::Landing if !armed && !on_ground => Some(YieldReason::OutsideDisarm),
            Phase::Landing if armed && !(mode.is_offboard() || mode == Px4Mode::LAND) => {
                Some(self.classify(mode))
            }
            Phase::Returning if mode == Px4Mode::RTL => Some(YieldReason::OperatorRtl),
            Phase::Returning if !armed && !on_ground => Some(YieldReason::OutsideDisarm),
            Phase::Returning if armed && !mode.is_offboard() => Some(self.classify(mode)),
            _ => None,
        };
        if let Some(reason) = yielded {
            self.yield_control(reason, out);
        }
    }

    /// A mode change the bridge did not ask for: PX4's failsafe, or someone else's choice.
    fn classify(&self, mode: Px4Mode) -> YieldReason {
        let critical = matches!(
            self.px4.system_status,
            Some(MavState::MAV_STATE_CRITICAL | MavState::MAV_STATE_EMERGENCY)
        );
        if critical || mode == Px4Mode::RTL || mode == Px4Mode::LAND {
            YieldReason::Failsafe { mode }
        } else {
            YieldReason::ModeChanged { mode }
        }
    }
}

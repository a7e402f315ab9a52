//! An operator's HOLD, LAND and RTL in every phase, also between ARM and OFFBOARD, and the
//! aborted launch's disarm.
//!
//! | phase | on the ground | in the air |
//! | --- | --- | --- |
//! | Ready (and before) | HOLD blocks a launch until START; LAND, RTL: nothing to do | — |
//! | Priming (nothing armed) | the launch ends (HOLD also blocks the next until START) | — |
//! | Arming, EnteringOffboard, Climbing | the launch ends: the vehicle this launch armed is disarmed (`Disarming`), then `Ready` | Climbing: HOLD holds where it is; before OFFBOARD took, HOLD lands; LAND lands; RTL returns |
//! | Mission | — | HOLD holds; LAND lands; RTL returns |
//! | Landing | — | LAND: already; HOLD, RTL: refused (PX4 is landing) |
//! | Returning, Landed, Yielded | — | refused: the bridge commands nothing there |
//!
//! An abort never waits behind a command in flight: the ARM or OFFBOARD request is retired
//! (said in the log), and no further ARM or OFFBOARD request goes out in that launch.

use super::{ArmProof, Bridge, Event, Output, Phase, authority::DISARM_AFTER_ACK, launch::CONFIRM};
use laei_proto::dialect::{LaeiAckResult, LaeiCommand};
use mavlink::dialects::common::MavCmd;
use std::time::Duration;

/// What an operator's stop command asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    Hold,
    Land,
    Rtl,
}

impl Stop {
    pub fn from_command(c: LaeiCommand) -> Option<Self> {
        match c {
            LaeiCommand::LAEI_COMMAND_HOLD => Some(Stop::Hold),
            LaeiCommand::LAEI_COMMAND_LAND => Some(Stop::Land),
            LaeiCommand::LAEI_COMMAND_RTL => Some(Stop::Rtl),
            _ => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Stop::Hold => "HOLD",
            Stop::Land => "LAND",
            Stop::Rtl => "RTL",
        }
    }
}

impl Bridge {
    /// An operator's HOLD, LAND or RTL: the answer, and what the UAV did (for the swarm's
    /// STATUSTEXT, so the console can show it).
    pub(super) fn operator_stop(
        &mut self,
        now: Duration,
        stop: Stop,
        out: &mut Vec<Output>,
    ) -> (LaeiAckResult, String) {
        use LaeiAckResult::*;
        let name = stop.name();
        let on_ground = self.on_ground();
        match (&self.phase, stop) {
            (Phase::WaitPx4 | Phase::WaitPosition | Phase::Ready, Stop::Hold) => {
                self.holding = true;
                (
                    LAEI_ACK_RESULT_ACCEPTED,
                    "HOLD: no launch until START".into(),
                )
            }
            (Phase::Priming { .. }, _) => {
                self.holding |= stop == Stop::Hold;
                self.abandon_launch(format!("operator {name} before ARM"), out);
                (
                    LAEI_ACK_RESULT_ACCEPTED,
                    format!("{name}: launch ended before ARM, on the ground disarmed"),
                )
            }
            (Phase::Arming { .. } | Phase::EnteringOffboard { .. }, _)
            | (Phase::Climbing { .. }, _)
                if on_ground || matches!(self.phase, Phase::Arming { .. }) =>
            {
                self.holding |= stop == Stop::Hold;
                if let Some(cmd) = self.commands.in_flight()
                    && cmd != MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                {
                    self.commands.supersede();
                    out.push(Output::Event(Event::CommandSuperseded {
                        command: cmd,
                        by: name,
                    }));
                }
                self.start_disarming(now, format!("operator {name} during the launch"), out);
                (
                    LAEI_ACK_RESULT_ACCEPTED,
                    format!("{name}: launch aborted on the ground, disarming"),
                )
            }
            (Phase::Climbing { .. } | Phase::Mission, Stop::Hold) => {
                self.holding = true;
                (LAEI_ACK_RESULT_ACCEPTED, "HOLD: holding position".into())
            }
            // Off the ground before OFFBOARD took: the bridge holds no position of its own
            // there, so a HOLD lands, as LAND does.
            (
                Phase::EnteringOffboard { .. } | Phase::Climbing { .. } | Phase::Mission,
                Stop::Land | Stop::Hold,
            ) => {
                self.holding |= stop == Stop::Hold;
                self.supersede_for(name, out);
                self.command = None;
                self.request_land(now, out);
                self.set_phase(self.landing_phase(), out);
                (LAEI_ACK_RESULT_ACCEPTED, format!("{name}: landing here"))
            }
            (
                Phase::EnteringOffboard { .. } | Phase::Climbing { .. } | Phase::Mission,
                Stop::Rtl,
            ) => {
                self.supersede_for(name, out);
                self.command = None;
                self.send_command(now, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7], out);
                self.set_phase(Phase::Returning, out);
                (LAEI_ACK_RESULT_ACCEPTED, "RTL: PX4 returns home".into())
            }
            (Phase::Landing { .. }, Stop::Land) => {
                (LAEI_ACK_RESULT_ACCEPTED, "LAND: already landing".into())
            }
            (Phase::Disarming { .. }, _) => {
                self.holding |= stop == Stop::Hold;
                (
                    LAEI_ACK_RESULT_ACCEPTED,
                    format!("{name}: launch already aborted, disarming"),
                )
            }
            (phase, _) => (
                LAEI_ACK_RESULT_UNSUPPORTED,
                format!("{name}: nothing to do in phase {}", phase.name()),
            ),
        }
    }

    /// Retires the command in flight for an operator's command, saying so.
    fn supersede_for(&mut self, by: &'static str, out: &mut Vec<Output>) {
        if let Some(command) = self.commands.supersede() {
            out.push(Output::Event(Event::CommandSuperseded { command, by }));
        }
    }

    /// The launch is aborted on the ground: disarm what it armed, then `Ready`.
    pub(super) fn start_disarming(&mut self, now: Duration, why: String, out: &mut Vec<Output>) {
        let (launch, proof) = match &self.phase {
            Phase::Arming { launch, .. } => (launch.clone(), ArmProof::Unknown),
            Phase::EnteringOffboard { launch, proof, .. } => (launch.clone(), *proof),
            // OFFBOARD took (it was asked for and shown): it stays the one mode allowed.
            Phase::Climbing { .. } => (
                super::launch::Launch {
                    offboards: 1,
                    seen_offboard: true,
                    ..super::launch::Launch::new(laei_link::px4::Px4Mode::OFFBOARD)
                },
                ArmProof::Seen,
            ),
            _ => return self.abandon_launch(why, out),
        };
        self.set_phase(
            Phase::Disarming {
                since: now,
                launch,
                proof,
                why,
                disarms: 0,
            },
            out,
        );
        self.advance_disarming(now, out);
    }

    /// Disarming: DISARM while the vehicle is (or is known to have been made) armed by this
    /// launch; `Ready` once it is disarmed and no ARM of it can still take effect.
    pub(super) fn advance_disarming(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Phase::Disarming {
            since,
            proof,
            why,
            disarms,
            ..
        } = &self.phase
        else {
            return;
        };
        let (since, proof, why, disarms) = (*since, *proof, why.clone(), *disarms);
        let acked_not_yet_shown = match proof {
            ArmProof::Acked { at } => self.heard_at.is_none_or(|h| h < at + DISARM_AFTER_ACK),
            _ => false,
        };
        let in_flight = self.commands.in_flight();
        if self.px4.armed || acked_not_yet_shown {
            if !self.on_ground() {
                // Off the ground after all: land it rather than cut the motors.
                self.supersede_for("abort", out);
                self.request_land(now, out);
                self.set_phase(self.landing_phase(), out);
            } else if in_flight.is_none() && disarms >= self.cfg.px4.arm_attempts {
                // PX4 keeps it armed: stop streaming (PX4 disarms an idle vehicle on the
                // ground by itself, COM_DISARM_PRFLT) and say so.
                self.abandon_launch(format!("{why}; PX4 did not disarm"), out);
            } else if in_flight.is_none()
                && self.send_command(now, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7], out)
                && let Phase::Disarming { disarms, .. } = &mut self.phase
            {
                *disarms += 1;
            }
            return;
        }
        if in_flight == Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) && proof != ArmProof::Seen {
            return; // an ARM (or our DISARM) still in flight
        }
        let settled = proof != ArmProof::Unknown || now.saturating_sub(since) > CONFIRM;
        if settled {
            self.abandon_launch(why, out);
        }
    }
}

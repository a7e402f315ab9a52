//! The bridge's side of the swarm link: peers' states into the neighbour table, guidance from
//! the supervisors (see [`crate::guidance`]), this UAV's state out at 10 Hz, acknowledgements.

use super::{Bridge, Event, Output, Phase};
use crate::guidance::{CommandIn, GuidanceState, Outcome};
use crate::swarm::SwarmState;
use laei_proto::dialect as ld;
use laei_proto::dialect::{LaeiAckResult, LaeiUavFlags};
use laei_transforms::VmasPos;
use std::time::Duration;

/// State is published at this period (the issue asks for ≥ 5 Hz).
const STATE_PERIOD: Duration = Duration::from_millis(100);

/// PX4 streams LOCAL_POSITION_NED at 30 Hz on the onboard link.
const EXPECTED_POSITION_HZ: f64 = 30.0;

/// What guidance did, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum GuidanceEvent {
    Associated {
        term: u32,
        sysid: u8,
        previous: Option<u8>,
    },
    Obeyed {
        what: &'static str,
        detail: String,
    },
    Refused {
        what: &'static str,
        from: u8,
        reason: String,
        /// Expected, not worth a warning: guidance heard before the leader's first heartbeat.
        quiet: bool,
    },
    /// No guidance for τ_comm: fallback autonomy with the last assignment and η.
    Fallback,
    /// Guidance is arriving again.
    Guided {
        sysid: u8,
        term: u32,
    },
    Command {
        command: String,
        applied: bool,
    },
}

/// Share of the expected PX4 position messages that arrived in the last second.
#[derive(Debug, Clone, Default)]
pub struct LinkQuality {
    window_start: Duration,
    count: u32,
    last: Option<u8>,
}

impl LinkQuality {
    pub fn on_position(&mut self, now: Duration) {
        self.roll(now);
        self.count += 1;
    }

    fn roll(&mut self, now: Duration) {
        let span = now.saturating_sub(self.window_start);
        if span >= Duration::from_secs(1) {
            let expected = EXPECTED_POSITION_HZ * span.as_secs_f64();
            self.last = Some((100.0 * f64::from(self.count) / expected).clamp(0.0, 100.0) as u8);
            self.window_start = now;
            self.count = 0;
        }
    }

    pub fn percent(&mut self, now: Duration) -> u8 {
        self.roll(now);
        self.last.unwrap_or(0)
    }
}

fn phase_code(p: &Phase) -> ld::LaeiPhase {
    use ld::LaeiPhase::*;
    match p {
        Phase::WaitPx4 => LAEI_PHASE_WAIT_PX4,
        Phase::WaitPosition => LAEI_PHASE_WAIT_POSITION,
        Phase::Ready => LAEI_PHASE_READY,
        Phase::Priming { .. } => LAEI_PHASE_PRIMING,
        Phase::Arming { .. } => LAEI_PHASE_ARMING,
        Phase::EnteringOffboard { .. } => LAEI_PHASE_ENTERING_OFFBOARD,
        Phase::Disarming { .. } => LAEI_PHASE_DISARMING,
        Phase::Climbing { .. } => LAEI_PHASE_CLIMBING,
        Phase::Mission => LAEI_PHASE_MISSION,
        Phase::Landing { .. } => LAEI_PHASE_LANDING,
        Phase::Returning => LAEI_PHASE_RETURNING,
        Phase::Landed { .. } => LAEI_PHASE_LANDED,
        Phase::Yielded { .. } => LAEI_PHASE_YIELDED,
    }
}

impl Bridge {
    /// What this bridge obeys.
    pub fn guidance(&self) -> &GuidanceState {
        &self.guidance
    }

    /// The goal being flown to (the supervisor's assignment, or the fleet file's).
    pub fn goal(&self) -> VmasPos {
        self.guidance.assignment().goal
    }

    /// Holding on an operator's HOLD.
    pub fn holding(&self) -> bool {
        self.holding
    }

    /// A message from the swarm link, sent by system `from` (already checked by the codec).
    #[must_use = "the outputs are what the core asks its shell to do: deliver every one"]
    pub fn on_swarm(&mut self, now: Duration, from: u8, msg: &ld::MavMessage) -> Vec<Output> {
        let mut out = Vec::new();
        let own = self.swarm_id();
        match msg {
            ld::MavMessage::LAEI_UAV_STATE(s) if s.uav_id == from && from != own => {
                match SwarmState::from_mavlink(s) {
                    Some(state) => self.neighbors.update(now, state),
                    None => self.neighbors.reject(),
                }
            }
            ld::MavMessage::LAEI_SUPERVISOR_HEARTBEAT(h) => {
                if let Outcome::Associated {
                    term,
                    sysid,
                    previous,
                } = self.guidance.on_heartbeat(now, from, h)
                {
                    out.push(guidance_event(GuidanceEvent::Associated {
                        term,
                        sysid,
                        previous,
                    }));
                }
            }
            ld::MavMessage::LAEI_GOAL_ASSIGNMENT(a) => {
                let before = self.guidance.assignment();
                let outcome = self.guidance.on_assignment(now, from, a);
                self.answer(
                    laei_proto::ids::GOAL_ASSIGNMENT,
                    "assignment",
                    from,
                    a.term,
                    a.epoch,
                    &outcome,
                    &mut out,
                );
                if outcome == Outcome::Obeyed {
                    let after = self.guidance.assignment();
                    if after.goal != before.goal {
                        self.at_goal_since = None;
                        self.all_done_since = None;
                    }
                    out.push(guidance_event(GuidanceEvent::Obeyed {
                        what: "assignment",
                        detail: format!(
                            "term {} epoch {}: goal {} at ({:.3}, {:.3})",
                            after.term, after.epoch, after.goal_id, after.goal.x, after.goal.y
                        ),
                    }));
                }
            }
            ld::MavMessage::LAEI_ETA(e) => {
                let outcome = self.guidance.on_eta(now, from, e);
                self.answer(
                    laei_proto::ids::ETA,
                    "eta",
                    from,
                    e.term,
                    e.epoch,
                    &outcome,
                    &mut out,
                );
                if outcome == Outcome::Obeyed {
                    let g = self.guidance.eta();
                    out.push(guidance_event(GuidanceEvent::Obeyed {
                        what: "eta",
                        detail: laei_config::Guidance::NAMES
                            .iter()
                            .zip(g.to_array())
                            .map(|(n, v)| format!("{n}={v}"))
                            .collect::<Vec<_>>()
                            .join(" "),
                    }));
                }
            }
            ld::MavMessage::LAEI_MISSION_COMMAND(c) => match self.guidance.on_command(now, from, c)
            {
                Some(CommandIn::New(cmd)) => {
                    let forced = c
                        .flags
                        .contains(ld::LaeiCommandFlags::LAEI_COMMAND_FLAGS_FORCE);
                    let result = self.apply_command(now, cmd, forced, &mut out);
                    self.last_command_result = result;
                    let applied = result == LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED;
                    out.push(self.ack(laei_proto::ids::MISSION_COMMAND, c.term, c.seq, result));
                    out.push(guidance_event(GuidanceEvent::Command {
                        command: format!("{cmd:?}"),
                        applied,
                    }));
                }
                Some(CommandIn::Again) => out.push(self.ack(
                    laei_proto::ids::MISSION_COMMAND,
                    c.term,
                    c.seq,
                    self.last_command_result,
                )),
                None => {}
            },
            _ => {}
        }
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn answer(
        &self,
        msgid: u32,
        what: &'static str,
        from: u8,
        term: u32,
        epoch: u32,
        outcome: &Outcome,
        out: &mut Vec<Output>,
    ) {
        let own = self.swarm_id();
        if let Some(ack) = crate::wire::guidance_ack(own, msgid, term, epoch, outcome) {
            out.push(Output::Swarm(ack));
        }
        if let Outcome::Refused(r) = outcome {
            out.push(guidance_event(GuidanceEvent::Refused {
                what,
                from,
                reason: r.to_string(),
                quiet: matches!(r, crate::guidance::Refusal::NotLeader { leader: None, .. }),
            }));
        }
    }

    fn ack(&self, msgid: u32, term: u32, epoch: u32, result: LaeiAckResult) -> Output {
        let own = self.swarm_id();
        Output::Swarm(crate::wire::ack(own, msgid, term, epoch, result))
    }

    /// LAUNCH/START/HOLD/LAND/RTL: ACCEPTED, NO_GO (a launch the checklist blocks) or
    /// UNSUPPORTED (not possible in this phase). HOLD, LAND and RTL are honoured in every phase
    /// that has something to stop ([`super::abort`]); what the UAV did goes to the swarm as a
    /// STATUSTEXT.
    fn apply_command(
        &mut self,
        now: Duration,
        cmd: ld::LaeiCommand,
        forced: bool,
        out: &mut Vec<Output>,
    ) -> LaeiAckResult {
        use LaeiAckResult::*;
        use ld::LaeiCommand::*;
        if let Some(stop) = super::Stop::from_command(cmd) {
            let (result, did) = self.operator_stop(now, stop, out);
            out.push(self.swarm_text(&did));
            return result;
        }
        match cmd {
            LAEI_COMMAND_LAUNCH => match self.request_launch(now, forced, out) {
                Ok(()) => LAEI_ACK_RESULT_ACCEPTED,
                Err(blocking) if !blocking.is_empty() => LAEI_ACK_RESULT_NO_GO,
                Err(_) => LAEI_ACK_RESULT_UNSUPPORTED,
            },
            // After landing or yielding there is no mission to start: say so rather than
            // accept and do nothing (a new flight is a new launch).
            LAEI_COMMAND_START
                if matches!(
                    self.phase,
                    Phase::Landing { .. }
                        | Phase::Returning
                        | Phase::Landed { .. }
                        | Phase::Yielded { .. }
                ) =>
            {
                LAEI_ACK_RESULT_UNSUPPORTED
            }
            LAEI_COMMAND_START => {
                self.holding = false;
                LAEI_ACK_RESULT_ACCEPTED
            }
            _ => LAEI_ACK_RESULT_UNSUPPORTED,
        }
    }

    /// A STATUSTEXT for the swarm link (the supervisors keep each UAV's last ones for the
    /// console).
    pub(super) fn swarm_text(&self, text: &str) -> Output {
        // 50 bytes on the wire, cut at a character boundary.
        let mut end = text.len().min(50);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        Output::Swarm(ld::MavMessage::STATUSTEXT(ld::STATUSTEXT_DATA {
            severity: ld::MavSeverity::MAV_SEVERITY_WARNING,
            text: text[..end].into(),
            ..Default::default()
        }))
    }

    /// Guided/fallback changes and the periodic state message.
    pub(super) fn swarm_tick(&mut self, now: Duration, out: &mut Vec<Output>) {
        if let Some(fallback) = self.guidance.poll(now) {
            out.push(guidance_event(if fallback {
                GuidanceEvent::Fallback
            } else {
                let (sysid, term) = self.guidance.leader().unwrap_or((0, 0));
                GuidanceEvent::Guided { sysid, term }
            }));
        }
        if now < self.next_state {
            return;
        }
        self.next_state = now + STATE_PERIOD;
        if let Some(msg) = self.state_message(now) {
            out.push(Output::Swarm(msg));
        }
    }

    /// This UAV's state; `None` once PX4's position is older than `[px4] position_timeout_s`
    /// (0.5 s), the age at which the bridge stops flying on it too: a UAV that does not know where
    /// it is reports nothing, so the supervisor's silence timer starts then (it used to go on
    /// publishing a stale position for 1 s, and a dead autopilot was detected 2 s after it died).
    fn state_message(&mut self, now: Duration) -> Option<ld::MavMessage> {
        let (at, p, v) = self.px4.position?;
        if now.saturating_sub(at).as_secs_f64() > self.cfg.px4.position_timeout_s {
            return None;
        }
        let t = self.cfg.transform;
        let pos = t.to_vmas(p);
        let vel = t.vel_to_vmas(v);
        let a = self.guidance.assignment();
        let mut flags = LaeiUavFlags::empty();
        let alive = self.monitor.alive();
        let set = |f: &mut LaeiUavFlags, on: bool, bit: LaeiUavFlags| f.set(bit, on);
        set(
            &mut flags,
            self.phase.in_control() && alive,
            LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL,
        );
        set(
            &mut flags,
            self.px4.mode.is_some_and(|m| m.is_offboard()) && self.phase.in_control(),
            LaeiUavFlags::LAEI_UAV_FLAGS_OFFBOARD,
        );
        set(
            &mut flags,
            self.guidance.in_fallback(),
            LaeiUavFlags::LAEI_UAV_FLAGS_FALLBACK,
        );
        set(
            &mut flags,
            self.yield_reason().is_some_and(|r| r.is_failsafe()),
            LaeiUavFlags::LAEI_UAV_FLAGS_FAILSAFE,
        );
        set(&mut flags, self.go(now), LaeiUavFlags::LAEI_UAV_FLAGS_GO);
        set(
            &mut flags,
            self.at_goal_since.is_some(),
            LaeiUavFlags::LAEI_UAV_FLAGS_GOAL_REACHED,
        );
        set(
            &mut flags,
            self.px4.armed,
            LaeiUavFlags::LAEI_UAV_FLAGS_ARMED,
        );
        set(&mut flags, alive, LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK);
        set(
            &mut flags,
            matches!(self.phase, Phase::Landed { .. })
                || (!self.px4.armed
                    && self.px4.landed
                        == Some(
                            mavlink::dialects::common::MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                        )),
            LaeiUavFlags::LAEI_UAV_FLAGS_LANDED,
        );
        set(
            &mut flags,
            self.holding,
            LaeiUavFlags::LAEI_UAV_FLAGS_HOLDING,
        );
        let checks = self.checklist(now);
        let report = crate::wire::StateReport {
            now,
            uav_id: self.swarm_id(),
            pos,
            vel,
            assignment: a,
            flags,
            guidance_age: self.guidance.age(now),
            phase: phase_code(&self.phase),
            battery_pct: self.battery_pct,
            link_quality_pct: self.link.percent(now),
            checks_passed: checks.passed,
            checks_failed: checks.failed,
            px4_custom_mode: self.px4.mode.map_or(0, |m| m.custom_mode()),
            yield_reason: self
                .yield_reason()
                .map_or(ld::LaeiYieldReason::LAEI_YIELD_REASON_NONE, |r| r.wire()),
            fleet_hash: self.cfg.fleet_hash,
        };
        Some(report.to_mavlink())
    }
}

impl Bridge {
    /// This UAV's system id on the swarm link (its fleet id; ids past 255 are refused by
    /// `validate()`).
    fn swarm_id(&self) -> u8 {
        u8::try_from(self.cfg.id).unwrap_or(0)
    }
}

fn guidance_event(e: GuidanceEvent) -> Output {
    Output::Event(Event::Guidance(e))
}

//! The launch gate and the arming sequence: the bridge waits on the ground in `Ready`, reports
//! its go/no-go checklist, and arms only on a launch.
//!
//! * **Checklist** ([`Checklist`], `LAEI_CHECK` bits in `LAEI_UAV_STATE`): PX4 link, PX4's
//!   pre-arm checks (SYS_STATUS health bit `MAV_SYS_STATUS_PREARM_CHECK`), a valid local
//!   position, the controller, disarmed on the ground, no operator HOLD — these must pass; the
//!   fleet-file hash against the leader's and every peer heard must pass too unless the operator
//!   forces the launch; a leading supervisor heard is needed unless the bridge launches itself
//!   (`auto_launch`); signing is reported. PX4 left in OFFBOARD on the ground (after a landing,
//!   or after its offboard-loss failsafe) fails its pre-arm check until it hears an offboard
//!   setpoint stream: there the check is deferred to the launch, whose priming stream is that
//!   signal, and it must pass before ARM.
//! * **Launch**: `LAEI_MISSION_COMMAND` LAUNCH from the leader (acknowledged ACCEPTED or NO_GO),
//!   or with `auto_launch` the first time the checklist is go (the overridable checks count as
//!   overridden: an automatic launch is the operator's go given in advance). Only one automatic
//!   launch that reached ARM per run.
//! * **Arming**: setpoints for `prime_s`, then ARM only while PX4 reports its pre-arm checks
//!   passing and its mode is still the one of the launch, at most `[px4] arm_attempts` times per
//!   launch; a refused ARM may be followed by another after 2 s, an unanswered one never: PX4 may
//!   have armed and been disarmed since, which no heartbeat need show, so the launch waits 3 s for
//!   a heartbeat that says armed and is otherwise abandoned. An ARM accepted goes on to OFFBOARD,
//!   asked for at most `arm_attempts` times too; a launch that cannot get OFFBOARD disarms the
//!   vehicle it armed (still on the ground, still in its mode) and is abandoned.

use super::{ArmProof, Bridge, Event, Output, Phase, RETRY_AFTER_REJECT, secs, set_mode_params};
use laei_link::px4::{self, Px4Mode};
use laei_proto::dialect::LaeiCheck;
use mavlink::dialects::common::{MavCmd, MavLandedState, MavResult};
use std::time::Duration;

/// How long a launch waits after priming for PX4's pre-arm checks before it is abandoned.
const PREARM_WAIT: Duration = Duration::from_secs(10);
/// A SYS_STATUS older than this says nothing about PX4's pre-arm checks now.
const PREARM_STALE: Duration = Duration::from_secs(3);
/// How long after OFFBOARD was accepted (or ARM sent, for the armed state) PX4's heartbeat may
/// take to show it (PX4 sends its heartbeat at 1 Hz).
pub(super) const CONFIRM: Duration = Duration::from_secs(3);
/// A STATUSTEXT this recent is taken to explain a refusal.
const TEXT_RECENT: Duration = Duration::from_secs(2);

/// Checks that must pass for any launch.
pub const REQUIRED: LaeiCheck = LaeiCheck::LAEI_CHECK_PX4_LINK
    .union(LaeiCheck::LAEI_CHECK_PX4_PREARM)
    .union(LaeiCheck::LAEI_CHECK_POSITION)
    .union(LaeiCheck::LAEI_CHECK_CONTROLLER)
    .union(LaeiCheck::LAEI_CHECK_ON_GROUND)
    .union(LaeiCheck::LAEI_CHECK_NOT_HOLDING);
/// Checks an operator may override with a forced launch.
pub const OVERRIDABLE: LaeiCheck =
    LaeiCheck::LAEI_CHECK_FLEET_MATCH.union(LaeiCheck::LAEI_CHECK_NEIGHBORS);

/// The go/no-go checklist: what passes and what fails; a check in neither does not apply, or is
/// `deferred` to the launch (it must pass before ARM, not before the launch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checklist {
    pub passed: LaeiCheck,
    pub failed: LaeiCheck,
    pub deferred: LaeiCheck,
}

impl Checklist {
    fn set(&mut self, check: LaeiCheck, ok: Option<bool>) {
        match ok {
            Some(true) => self.passed |= check,
            Some(false) => self.failed |= check,
            None => {}
        }
    }

    /// The failing checks that block a launch (`forced`: an operator overrides
    /// [`OVERRIDABLE`]; `needs_supervisor`: the launch must come from a supervisor heard now).
    pub fn blocking(&self, forced: bool, needs_supervisor: bool) -> LaeiCheck {
        let mut blocking = REQUIRED | OVERRIDABLE;
        if forced {
            blocking -= OVERRIDABLE;
        }
        if needs_supervisor {
            blocking |= LaeiCheck::LAEI_CHECK_SUPERVISOR;
        }
        let missing_required = REQUIRED - self.passed - self.failed - self.deferred;
        (self.failed | missing_required) & blocking
    }
}

/// Names of the checks in `c`, for logs and the console (`px4_prearm, neighbors`).
pub fn check_names(c: LaeiCheck) -> String {
    c.iter_names()
        .map(|(n, _)| n.trim_start_matches("LAEI_CHECK_").to_ascii_lowercase())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A launch in progress: it lives inside the launch phases and ends with them.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Launch {
    /// PX4's mode when the launch began: the only one it may be in until OFFBOARD shows.
    pub mode: Px4Mode,
    /// ARM and OFFBOARD requests sent in this launch.
    pub arms: u32,
    pub offboards: u32,
    /// PX4's heartbeat has shown the vehicle armed in OFFBOARD since the launch's ARM.
    pub seen_offboard: bool,
    /// No ARM before this (after a refusal), no OFFBOARD request before this (after one).
    pub retry_at: Option<Duration>,
    /// PX4's last refusal, for the report when the launch is abandoned.
    pub last_refusal: Option<String>,
}

impl Launch {
    pub(super) fn new(mode: Px4Mode) -> Self {
        Self {
            mode,
            arms: 0,
            offboards: 0,
            seen_offboard: false,
            retry_at: None,
            last_refusal: None,
        }
    }

    fn retry_ok(&self, now: Duration) -> bool {
        self.retry_at.is_none_or(|t| now >= t)
    }
}

impl Bridge {
    /// The go/no-go checklist now.
    pub fn checklist(&self, now: Duration) -> Checklist {
        let mut c = Checklist {
            passed: LaeiCheck::empty(),
            failed: LaeiCheck::empty(),
            deferred: LaeiCheck::empty(),
        };
        c.set(LaeiCheck::LAEI_CHECK_PX4_LINK, Some(self.monitor.alive()));
        let prearm = self.prearm_passing(now);
        // PX4 in OFFBOARD on the ground refuses to arm until it hears setpoints, which only a
        // launch sends: that check waits for the launch's priming (and must pass before ARM).
        let deferred = !prearm
            && self.px4.mode.is_some_and(|m| m.is_offboard())
            && !self.px4.armed
            && self.on_ground();
        if deferred {
            c.deferred |= LaeiCheck::LAEI_CHECK_PX4_PREARM;
        } else {
            c.set(LaeiCheck::LAEI_CHECK_PX4_PREARM, Some(prearm));
        }
        c.set(
            LaeiCheck::LAEI_CHECK_POSITION,
            Some(self.position_valid(now).is_some()),
        );
        // The model was loaded and its metadata checked before the core existed (or the
        // fallback controller was chosen): either way the controller is ready.
        c.set(LaeiCheck::LAEI_CHECK_CONTROLLER, Some(true));
        let leader_hash = self.guidance.leader_fleet_hash(now).filter(|h| *h != 0);
        c.set(
            LaeiCheck::LAEI_CHECK_FLEET_MATCH,
            leader_hash.map(|h| h == self.cfg.fleet_hash),
        );
        c.set(
            LaeiCheck::LAEI_CHECK_SIGNED,
            self.cfg.signed.then_some(true),
        );
        let stale = secs(self.cfg.control.neighbor_timeout_s);
        let heard = |id: &u32| {
            self.neighbors
                .all(now)
                .any(|(s, age)| s.id == *id && age <= stale)
        };
        c.set(
            LaeiCheck::LAEI_CHECK_NEIGHBORS,
            (!self.cfg.peers.is_empty()).then(|| self.cfg.peers.iter().all(heard)),
        );
        let supervisor = self.guidance.leader_fresh(now);
        c.set(
            LaeiCheck::LAEI_CHECK_SUPERVISOR,
            (supervisor || !self.cfg.auto_launch).then_some(supervisor),
        );
        c.set(
            LaeiCheck::LAEI_CHECK_ON_GROUND,
            Some(!self.px4.armed && self.on_ground()),
        );
        c.set(LaeiCheck::LAEI_CHECK_NOT_HOLDING, Some(!self.holding));
        c
    }

    fn prearm_passing(&self, now: Duration) -> bool {
        self.px4
            .prearm
            .filter(|(at, _)| now.saturating_sub(*at) <= PREARM_STALE)
            .is_some_and(|(_, ok)| ok)
    }

    pub(super) fn on_ground(&self) -> bool {
        self.px4.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
    }

    /// Ready on the ground and a launch from a supervisor would be accepted now.
    pub fn go(&self, now: Duration) -> bool {
        self.phase == Phase::Ready
            && self
                .checklist(now)
                .blocking(false, !self.cfg.auto_launch)
                .is_empty()
    }

    /// A LAUNCH from the leading supervisor: `Ok` when it starts, else the blocking checks (or
    /// an empty set when the bridge is not in `Ready`).
    pub(super) fn request_launch(
        &mut self,
        now: Duration,
        forced: bool,
        out: &mut Vec<Output>,
    ) -> Result<(), LaeiCheck> {
        if self.phase != Phase::Ready {
            return Err(LaeiCheck::empty());
        }
        let blocking = self.checklist(now).blocking(forced, false);
        if !blocking.is_empty() {
            out.push(Output::Event(Event::LaunchRefused { failed: blocking }));
            return Err(blocking);
        }
        self.start_launch(now, forced, out)
    }

    fn start_launch(
        &mut self,
        now: Duration,
        forced: bool,
        out: &mut Vec<Output>,
    ) -> Result<(), LaeiCheck> {
        // Fail closed: a launch needs PX4's mode, the one it must stay in until OFFBOARD.
        let Some(mode) = self.px4.mode else {
            return Err(LaeiCheck::LAEI_CHECK_PX4_LINK);
        };
        out.push(Output::Event(Event::LaunchAccepted { forced }));
        self.new_sortie();
        self.set_phase(
            Phase::Priming {
                since: now,
                launch: Launch::new(mode),
            },
            out,
        );
        Ok(())
    }

    /// The launch ends before OFFBOARD: back to `Ready`, reported to the log and the swarm.
    pub(super) fn abandon_launch(&mut self, reason: String, out: &mut Vec<Output>) {
        self.commands.supersede();
        self.command = None;
        out.push(self.swarm_text(&format!("launch abandoned: {reason}")));
        out.push(Output::Event(Event::LaunchAbandoned { reason }));
        self.set_phase(Phase::Ready, out);
    }

    pub(super) fn advance_ready(&mut self, now: Duration, out: &mut Vec<Output>) {
        if self.cfg.auto_launch && !self.auto_launch_used {
            // `--auto-launch` is the operator's go given in advance: what an operator may
            // override (a peer not heard, say, on a one-vehicle SITL) is logged, not waited for.
            let c = self.checklist(now);
            if c.blocking(true, false).is_empty() {
                let forced = !c.blocking(false, false).is_empty();
                let _ = self.start_launch(now, forced, out);
            }
        }
    }

    pub(super) fn advance_priming(
        &mut self,
        now: Duration,
        since: Duration,
        out: &mut Vec<Output>,
    ) {
        if self.holding {
            return self.abandon_launch("operator HOLD".into(), out);
        }
        if self.position_valid(now).is_none() {
            return self.abandon_launch("no valid local position".into(), out);
        }
        let Phase::Priming { launch, .. } = &self.phase else {
            return;
        };
        let primed = now.saturating_sub(since) >= secs(self.cfg.control.prime_s);
        if !(primed && launch.retry_ok(now)) || self.commands.in_flight().is_some() {
            return;
        }
        if self.prearm_passing(now) {
            self.send_arm(now, out);
        } else if now.saturating_sub(since) > secs(self.cfg.control.prime_s) + PREARM_WAIT {
            let why = format!(
                "PX4's pre-arm checks did not pass within {} s{}",
                PREARM_WAIT.as_secs(),
                self.recent_text(now)
            );
            self.abandon_launch(why, out);
        }
    }

    fn send_arm(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Phase::Priming { launch, .. } = &self.phase else {
            return;
        };
        let mut launch = launch.clone();
        // One copy per attempt: a resent ARM would be another ARM.
        let cmd = laei_link::command::command_long(
            self.cfg.px4_sysid,
            super::AUTOPILOT_COMPONENT,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let Ok(cmd) = self.commands.start(now, cmd, Some(1)) else {
            return; // another command in flight: the next tick asks again
        };
        launch.arms += 1;
        launch.retry_at = None;
        if self.cfg.auto_launch {
            self.auto_launch_used = true;
        }
        self.counters.arm_requests += 1;
        out.push(Output::Mavlink(
            mavlink::dialects::common::MavMessage::COMMAND_LONG(cmd),
        ));
        self.set_phase(Phase::Arming { since: now, launch }, out);
    }

    /// Arming: a heartbeat that shows the vehicle armed answers an ARM whose ACK was lost; an
    /// unanswered ARM with no such heartbeat within [`CONFIRM`] ends the launch.
    pub(super) fn advance_arming(&mut self, now: Duration, since: Duration, out: &mut Vec<Output>) {
        if self.px4.armed {
            return self.armed_by_launch(now, ArmProof::Seen, out);
        }
        let arm_in_flight = self.commands.in_flight() == Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        #[cfg(test)]
        if self.knobs.legacy_rearm_after_unanswered && !arm_in_flight {
            return self.on_arm_refused(now, MavResult::MAV_RESULT_FAILED, out);
        }
        if !arm_in_flight && now.saturating_sub(since) > CONFIRM {
            let why = format!(
                "ARM went unanswered and the vehicle never showed armed{}; not resending",
                self.recent_text(now)
            );
            self.abandon_launch(why, out);
        }
    }

    /// PX4's answer to ARM (`None`: no answer in time).
    pub(super) fn on_arm_answer(
        &mut self,
        now: Duration,
        result: Option<MavResult>,
        out: &mut Vec<Output>,
    ) {
        match result {
            Some(MavResult::MAV_RESULT_ACCEPTED) => {
                self.armed_by_launch(now, ArmProof::Acked { at: now }, out)
            }
            // Unanswered: wait in Arming for a heartbeat (see `advance_arming`).
            None => {}
            Some(refused) => self.on_arm_refused(now, refused, out),
        }
    }

    fn on_arm_refused(&mut self, now: Duration, refused: MavResult, out: &mut Vec<Output>) {
        let answer = px4::result_name(refused);
        let text = self.recent_text(now);
        let max = self.cfg.px4.arm_attempts;
        let Phase::Arming { launch, .. } = &self.phase else {
            return;
        };
        let mut launch = launch.clone();
        launch.last_refusal = Some(format!("{answer}{text}"));
        if launch.arms >= max {
            let why = format!("PX4 refused ARM {} times: {answer}{text}", launch.arms);
            return self.abandon_launch(why, out);
        }
        // Streaming on; the next ARM only once PX4 reports its checks passing again.
        launch.retry_at = Some(now + RETRY_AFTER_REJECT);
        let since = now.saturating_sub(secs(self.cfg.control.prime_s));
        self.set_phase(Phase::Priming { since, launch }, out);
    }

    /// The launch's ARM took: ask for OFFBOARD.
    pub(super) fn armed_by_launch(
        &mut self,
        now: Duration,
        proof: ArmProof,
        out: &mut Vec<Output>,
    ) {
        let Phase::Arming { launch, .. } = &self.phase else {
            return;
        };
        let launch = launch.clone();
        if self.commands.in_flight() == Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) {
            self.commands.supersede(); // answered by the heartbeat
        }
        self.set_phase(
            Phase::EnteringOffboard {
                since: now,
                launch,
                proof,
            },
            out,
        );
        self.request_offboard(now, out);
    }

    fn request_offboard(&mut self, now: Duration, out: &mut Vec<Output>) {
        let cmd = laei_link::command::command_long(
            self.cfg.px4_sysid,
            super::AUTOPILOT_COMPONENT,
            MavCmd::MAV_CMD_DO_SET_MODE,
            set_mode_params(Px4Mode::OFFBOARD),
        );
        let Phase::EnteringOffboard { since, launch, .. } = &mut self.phase else {
            return;
        };
        let Ok(cmd) = self.commands.start(now, cmd, None) else {
            return;
        };
        launch.offboards += 1;
        launch.retry_at = None;
        *since = now;
        out.push(Output::Mavlink(
            mavlink::dialects::common::MavMessage::COMMAND_LONG(cmd),
        ));
    }

    /// PX4 refused OFFBOARD, or did not answer: ask again after 2 s.
    pub(super) fn on_offboard_refused(&mut self, now: Duration, result: Option<MavResult>) {
        if let Phase::EnteringOffboard { launch, .. } = &mut self.phase {
            launch.last_refusal = Some(result.map_or("no answer".to_string(), px4::result_name));
            launch.retry_at = Some(now + RETRY_AFTER_REJECT);
        }
    }

    pub(super) fn advance_entering_offboard(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Phase::EnteringOffboard {
            since,
            launch,
            proof,
        } = &self.phase
        else {
            return;
        };
        let confirmed = self.px4.mode.is_some_and(|m| m.is_offboard()) && self.px4.armed;
        let waited = now.saturating_sub(*since) > CONFIRM;
        let idle = self.commands.in_flight().is_none();
        if confirmed && idle {
            // OFFBOARD holds: the launch is over, the flight begins.
            self.airborne_since = Some(now);
            self.set_phase(Phase::Climbing { since: now }, out);
        } else if *proof != ArmProof::Seen && !self.px4.armed && waited {
            // ARM was accepted but the vehicle never showed armed: disarmed before we saw it.
            self.yield_control(super::YieldReason::OutsideDisarm, out);
        } else if idle && (launch.retry_at.is_some_and(|t| now >= t) || waited) {
            if launch.offboards >= self.cfg.px4.arm_attempts {
                self.abandon_armed(now, out);
            } else {
                self.request_offboard(now, out);
            }
        }
    }

    /// OFFBOARD never took: disarm the vehicle this launch armed, still on the ground in its
    /// mode, and abandon.
    fn abandon_armed(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Phase::EnteringOffboard { launch, .. } = &self.phase else {
            return;
        };
        let refusal = launch
            .last_refusal
            .clone()
            .unwrap_or_else(|| "no OFFBOARD".into());
        let attempts = self.cfg.px4.arm_attempts;
        let why = format!("PX4 did not enter OFFBOARD after {attempts} requests ({refusal})");
        self.start_disarming(now, why, out);
    }

    /// `": <PX4's text>"` when PX4 said something in the last couple of seconds.
    pub(super) fn recent_text(&self, now: Duration) -> String {
        match &self.px4.text {
            Some((at, t)) if now.saturating_sub(*at) <= TEXT_RECENT => format!(" (PX4: {t})"),
            _ => String::new(),
        }
    }
}

//! The supervisor core (paper §3.2, Algorithm 1), sans-IO: swarm-link messages and time in,
//! messages to broadcast, journal snapshots and events out. `laei mothership` wraps it in a tokio
//! shell (`daemon`); tests drive it with a virtual clock.
//!
//! * **Failure detection**: a UAV that was heard and has not landed fails when its state has
//!   not arrived for `state_timeout_s`, when it reports FAILSAFE (PX4 took over) or when its
//!   battery is below `critical_battery_pct`. A failure triggers [`crate::recover`] over the
//!   UAVs still operational, a new epoch and the η rules with `recovering = true`.
//! * **Refinement**: every `reassign_period_s`, one pairwise-exchange pass over the operational
//!   UAVs with `ε = η.tau_reassign`; accepted swaps open a new epoch.
//! * **η rules**: [`crate::eta::recommend`] per UAV from its link quality, neighbours within
//!   `2·α_safe`, progress and the swarm's failures; sent when they change.
//! * **Guidance delivery**: every assignment carries `(term, epoch)`; the UAV acknowledges with
//!   `LAEI_ACK`; unacknowledged guidance and, at `resend_s`, all guidance is sent again.
//! * **Backup**: a supervisor in standby mirrors the active one (its heartbeats, assignments and
//!   η) and takes over with `term + 1` when no active supervisor is heard for `takeover_s`. An
//!   active supervisor that hears a higher term steps down to standby.
//! * **Journal**: whenever term, epoch, assignment, failed set or η change, a [`Snapshot`] is
//!   output *before* the messages that announce the change; the shell persists it first, so
//!   nothing a UAV acknowledged can be lost by a crash.

use crate::assign::{pairwise_exchange_round, total_cost};
use crate::eta::{self, Eta, UavContext};
use crate::recovery::{RecoveryParams, recover};
use laei_proto::dialect::*;
use laei_transforms::VmasPos;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

mod requests;
pub mod stall;
mod types;
pub use requests::LaunchPlan;

pub use types::*;

/// The supervisor.
#[derive(Debug)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    active: bool,
    term: u32,
    epoch: u32,
    goals: BTreeMap<u8, Goal>,
    failed: BTreeSet<u8>,
    eta: BTreeMap<u8, Eta>,
    acked: BTreeMap<u8, (u32, u32)>,
    uavs: BTreeMap<u8, UavRecord>,
    recoveries: u32,
    command_seq: u32,
    /// Last time an active supervisor other than this one was heard, its term and id.
    peer: Option<(Duration, u32, u8)>,
    /// When the own-id alarm was last raised.
    own_id_alarm: Option<Duration>,
    started: Option<Duration>,
    next_heartbeat: Duration,
    next_reassign: Duration,
    next_resend: Duration,
    recovering_until: Option<Duration>,
    /// Deaf to the whole swarm since (see the silence check in `tick`), and when it last heard
    /// the swarm again: silence is counted from then, so no UAV is failed for the outage.
    deaf_since: Option<Duration>,
    heard_again: Option<Duration>,
    /// Resumed from a journal and not yet leading or following: hearing a higher term now is
    /// this supervisor stepping down.
    resumed: bool,
    rng: ChaCha8Rng,
    stats: SupervisorStats,
    /// Who has stopped getting closer to its goal, and the pairs a stall swap holds.
    stalls: stall::StallWatch,
    /// Stalled UAVs with no parked neighbour to swap with (η rule R6), at the last round.
    squeezed: BTreeSet<u8>,
}

fn heartbeat_state(active: bool) -> LaeiSupervisorState {
    if active {
        LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE
    } else {
        LaeiSupervisorState::LAEI_SUPERVISOR_STATE_STANDBY
    }
}

impl Supervisor {
    /// A fresh supervisor: the primary starts active in term 1 with the fleet file's goals; the
    /// backup starts in standby.
    pub fn new(cfg: SupervisorConfig) -> Self {
        let goals = cfg
            .uavs
            .iter()
            .enumerate()
            .map(|(i, (id, g))| {
                (
                    *id,
                    Goal {
                        id: i as u8,
                        pos: [g.x, g.y],
                    },
                )
            })
            .collect();
        let uavs = cfg
            .uavs
            .iter()
            .map(|(id, _)| {
                (
                    *id,
                    UavRecord {
                        id: *id,
                        state: None,
                        last_heard: None,
                        assigned_distance: 0.0,
                        last_sent: None,
                        command_ack: None,
                        assignment_ack: None,
                        eta_ack: None,
                        last_text: None,
                    },
                )
            })
            .collect();
        let eta = cfg.uavs.iter().map(|(id, _)| (*id, cfg.base_eta)).collect();
        let active = cfg.role == Role::Primary;
        Self {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            active,
            term: u32::from(active),
            epoch: 0,
            goals,
            failed: BTreeSet::new(),
            eta,
            acked: BTreeMap::new(),
            uavs,
            recoveries: 0,
            command_seq: 0,
            peer: None,
            own_id_alarm: None,
            started: None,
            next_heartbeat: Duration::ZERO,
            next_reassign: Duration::ZERO,
            next_resend: Duration::ZERO,
            recovering_until: None,
            deaf_since: None,
            heard_again: None,
            resumed: false,
            stats: SupervisorStats::default(),
            stalls: stall::StallWatch::default(),
            squeezed: BTreeSet::new(),
            cfg,
        }
    }

    /// Resumes from a journal snapshot, in standby whatever the role: it listens for
    /// `takeover_s`, mirrors an active supervisor if one is heard (a backup that took over
    /// meanwhile has the higher term), and otherwise takes over with the journalled term + 1,
    /// so UAVs that followed anyone in between follow it again.
    pub fn resume(cfg: SupervisorConfig, snap: Snapshot) -> Self {
        let mut s = Self::new(cfg);
        s.active = false;
        s.resumed = true;
        s.term = snap.term;
        s.epoch = snap.epoch;
        s.goals = snap.goals;
        s.failed = snap.failed;
        for (id, e) in snap.eta {
            s.eta.insert(id, e);
        }
        s.acked = snap.acked;
        s.recoveries = snap.recoveries;
        s.command_seq = snap.command_seq;
        s
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            format: SNAPSHOT_FORMAT.into(),
            term: self.term,
            epoch: self.epoch,
            goals: self.goals.clone(),
            failed: self.failed.clone(),
            eta: self.eta.clone(),
            recoveries: self.recoveries,
            command_seq: self.command_seq,
            acked: self.acked.clone(),
        }
    }

    pub fn active(&self) -> bool {
        self.active
    }
    pub fn term(&self) -> u32 {
        self.term
    }
    pub fn epoch(&self) -> u32 {
        self.epoch
    }
    pub fn role(&self) -> Role {
        self.cfg.role
    }
    pub fn sysid(&self) -> u8 {
        self.cfg.sysid
    }
    pub fn config(&self) -> &SupervisorConfig {
        &self.cfg
    }
    pub fn stats(&self) -> SupervisorStats {
        self.stats
    }
    pub fn failed(&self) -> &BTreeSet<u8> {
        &self.failed
    }
    pub fn goals(&self) -> &BTreeMap<u8, Goal> {
        &self.goals
    }
    pub fn eta_of(&self, id: u8) -> Option<&Eta> {
        self.eta.get(&id)
    }
    pub fn acked(&self) -> &BTreeMap<u8, (u32, u32)> {
        &self.acked
    }
    pub fn uavs(&self) -> impl Iterator<Item = &UavRecord> {
        self.uavs.values()
    }
    pub fn recoveries(&self) -> u32 {
        self.recoveries
    }
    /// The active peer last heard: (when, term, system id).
    pub fn peer(&self) -> Option<(Duration, u32, u8)> {
        self.peer
    }

    /// Handles one message from the swarm link (`from` is the sender's system id).
    #[must_use = "the outputs are what the core asks its shell to do: deliver every one"]
    pub fn on_message(&mut self, now: Duration, from: u8, msg: &MavMessage) -> Vec<Output> {
        self.started.get_or_insert(now);
        let mut out = Vec::new();
        match msg {
            MavMessage::LAEI_UAV_STATE(s) => self.on_state(now, from, s, &mut out),
            MavMessage::LAEI_ACK(a) if a.uav_id == from => {
                self.stats.acks += 1;
                if let Some(rec) = self.uavs.get_mut(&a.uav_id) {
                    let ack = Some((a.term, a.epoch, a.result));
                    match a.acked_msgid {
                        laei_proto::ids::MISSION_COMMAND => rec.command_ack = ack,
                        laei_proto::ids::GOAL_ASSIGNMENT => rec.assignment_ack = ack,
                        laei_proto::ids::ETA => rec.eta_ack = ack,
                        _ => {}
                    }
                }
                if a.acked_msgid == laei_proto::ids::GOAL_ASSIGNMENT {
                    if a.result == LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED {
                        let e = self.acked.entry(a.uav_id).or_insert((0, 0));
                        if (a.term, a.epoch) > *e {
                            *e = (a.term, a.epoch);
                        }
                    } else {
                        self.stats.refused_by_uav += 1;
                    }
                }
            }
            MavMessage::STATUSTEXT(t) => {
                if let Some(rec) = self.uavs.get_mut(&from) {
                    let end = t.text.iter().position(|b| *b == 0).unwrap_or(t.text.len());
                    let text = String::from_utf8_lossy(&t.text[..end]).into_owned();
                    rec.last_text = Some((now, text));
                }
            }
            MavMessage::LAEI_SUPERVISOR_HEARTBEAT(_) if from == self.cfg.sysid => {
                self.own_id_heard(now, laei_proto::ids::SUPERVISOR_HEARTBEAT, &mut out)
            }
            MavMessage::LAEI_GOAL_ASSIGNMENT(_) if from == self.cfg.sysid => {
                self.own_id_heard(now, laei_proto::ids::GOAL_ASSIGNMENT, &mut out)
            }
            MavMessage::LAEI_ETA(_) if from == self.cfg.sysid => {
                self.own_id_heard(now, laei_proto::ids::ETA, &mut out)
            }
            MavMessage::LAEI_MISSION_COMMAND(_) if from == self.cfg.sysid => {
                self.own_id_heard(now, laei_proto::ids::MISSION_COMMAND, &mut out)
            }
            MavMessage::LAEI_SUPERVISOR_HEARTBEAT(_)
            | MavMessage::LAEI_GOAL_ASSIGNMENT(_)
            | MavMessage::LAEI_ETA(_)
                if !self.is_supervisor(from) =>
            {
                self.stats.refused_not_supervisor += 1;
            }
            MavMessage::LAEI_SUPERVISOR_HEARTBEAT(h) => {
                self.on_peer_heartbeat(now, from, h, &mut out)
            }
            MavMessage::LAEI_GOAL_ASSIGNMENT(a)
                if !self.active
                    && self.is_leader(from)
                    && a.term >= self.term
                    && self.uavs.contains_key(&a.target_uav) =>
            {
                if let Err(reason) = self.mirrorable(a) {
                    self.stats.mirror_refused += 1;
                    out.push(Output::Event(SupervisorEvent::MirrorRefused {
                        from,
                        reason,
                    }));
                    return out;
                }
                let changed = self.goals.get(&a.target_uav).map(|g| (g.id, g.pos))
                    != Some((a.goal_id, [f64::from(a.goal_x), f64::from(a.goal_y)]));
                self.goals.insert(
                    a.target_uav,
                    Goal {
                        id: a.goal_id,
                        pos: [f64::from(a.goal_x), f64::from(a.goal_y)],
                    },
                );
                if a.epoch > self.epoch {
                    self.epoch = a.epoch;
                }
                if changed {
                    out.push(Output::Journal(self.snapshot()));
                }
            }
            MavMessage::LAEI_ETA(e) if !self.active && self.is_leader(from) => {
                let v = laei_proto::eta::from_wire(e);
                if v.to_array().iter().all(|x| x.is_finite()) {
                    if e.target_uav == 0 {
                        for slot in self.eta.values_mut() {
                            *slot = v;
                        }
                    } else if let Some(slot) = self.eta.get_mut(&e.target_uav) {
                        *slot = v;
                    }
                }
            }
            _ => {}
        }
        out
    }

    /// One of the fleet file's two supervisors.
    fn is_supervisor(&self, id: u8) -> bool {
        id == self.cfg.ms.primary_sysid || id == self.cfg.ms.backup_sysid
    }

    fn own_id_heard(&mut self, now: Duration, msgid: u32, out: &mut Vec<Output>) {
        self.stats.own_id_heard += 1;
        let due = self
            .own_id_alarm
            .is_none_or(|t| now.saturating_sub(t) >= Duration::from_secs(10));
        if due {
            self.own_id_alarm = Some(now);
            out.push(Output::Event(SupervisorEvent::OwnIdHeard {
                msgid,
                count: self.stats.own_id_heard,
            }));
        }
    }

    /// Whether the standby may mirror the leader's assignment: checked as a bridge checks it
    /// (finite, inside the geofence) and against the fleet (a UAV it has).
    fn mirrorable(&self, a: &LAEI_GOAL_ASSIGNMENT_DATA) -> Result<(), String> {
        let (x, y) = (f64::from(a.goal_x), f64::from(a.goal_y));
        if !x.is_finite() || !y.is_finite() {
            return Err(format!(
                "goal ({x}, {y}) for UAV {} is not finite",
                a.target_uav
            ));
        }
        let b = self.cfg.bounds;
        if x < b[0] || x > b[2] || y < b[1] || y > b[3] {
            return Err(format!(
                "goal ({x:.3}, {y:.3}) for UAV {} is outside the geofence {b:?}",
                a.target_uav
            ));
        }
        Ok(())
    }

    fn is_leader(&self, from: u8) -> bool {
        matches!(self.peer, Some((_, _, id)) if id == from)
    }

    fn on_state(
        &mut self,
        now: Duration,
        from: u8,
        s: &LAEI_UAV_STATE_DATA,
        out: &mut Vec<Output>,
    ) {
        if s.uav_id != from {
            return;
        }
        let finite = [s.x, s.y, s.vx, s.vy, s.goal_x, s.goal_y]
            .iter()
            .all(|v| v.is_finite());
        let Some(rec) = self.uavs.get_mut(&s.uav_id) else {
            return;
        };
        if !finite {
            return;
        }
        rec.state = Some(s.clone());
        rec.last_heard = Some(now);
        if !self.active || self.failed.contains(&s.uav_id) {
            return;
        }
        let battery_low = s.battery_remaining >= 0
            && f64::from(s.battery_remaining) < self.cfg.ms.critical_battery_pct;
        let failsafe = s.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_FAILSAFE);
        if failsafe || battery_low {
            let reason = if failsafe {
                "reported failsafe (PX4 took control)".to_string()
            } else {
                format!("critical battery {} %", s.battery_remaining)
            };
            self.fail(now, s.uav_id, reason, 0.0, out);
        }
    }

    fn on_peer_heartbeat(
        &mut self,
        now: Duration,
        from: u8,
        h: &LAEI_SUPERVISOR_HEARTBEAT_DATA,
        out: &mut Vec<Output>,
    ) {
        if h.state != LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE {
            return;
        }
        let higher = h.term > self.term || (h.term == self.term && from < self.cfg.sysid);
        if self.resumed {
            self.resumed = false;
            if h.term > self.term {
                // Back from a restart to find a higher term: it steps down (it never led again).
                self.stats.step_downs += 1;
                out.push(Output::Event(SupervisorEvent::SteppedDown {
                    term: h.term,
                    by: from,
                }));
            }
        }
        if self.active {
            if higher {
                self.active = false;
                self.stats.step_downs += 1;
                out.push(Output::Event(SupervisorEvent::SteppedDown {
                    term: h.term,
                    by: from,
                }));
            } else {
                return;
            }
        }
        // Standby: mirror the leader.
        let new_leader = !self.is_leader(from);
        self.peer = Some((now, h.term, from));
        let mut changed = false;
        if h.term > self.term {
            self.term = h.term;
            changed = true;
        }
        if h.epoch > self.epoch {
            self.epoch = h.epoch;
            changed = true;
        }
        let failed: BTreeSet<u8> = laei_proto::bits(&h.failed).into_iter().collect();
        if failed != self.failed {
            self.failed = failed;
            changed = true;
        }
        if self.recoveries < u32::from(h.recoveries) {
            self.recoveries = u32::from(h.recoveries);
        }
        if new_leader {
            out.push(Output::Event(SupervisorEvent::Mirrored {
                term: h.term,
                from,
            }));
        }
        if changed {
            out.push(Output::Journal(self.snapshot()));
        }
    }

    /// Advances time: heartbeats, takeover, failure detection, refinement, η, resends.
    #[must_use = "the outputs are what the core asks its shell to do: deliver every one"]
    pub fn tick(&mut self, now: Duration) -> Vec<Output> {
        let started = *self.started.get_or_insert(now);
        let mut out = Vec::new();
        if !self.active {
            let last = self.peer.map(|(t, _, _)| t).unwrap_or(started);
            let silent = now.saturating_sub(last);
            if silent >= Duration::from_secs_f64(self.cfg.ms.takeover_s) {
                self.take_over(now, silent, &mut out);
            } else {
                if now >= self.next_heartbeat {
                    self.next_heartbeat = now + self.heartbeat_period();
                    out.push(Output::Send(self.heartbeat()));
                }
                return out;
            }
        }
        // Failure by silence, but only while the others are heard: when even the freshest state
        // is older than half the timeout, this supervisor has lost the swarm link (a partition,
        // its own network). Failing everyone in turn would plan recoveries for no one and leave
        // the swarm marked failed when the link comes back, so it waits, and once it hears the
        // swarm again counts each UAV's silence from then.
        let timeout = Duration::from_secs_f64(self.cfg.ms.state_timeout_s);
        let live = |r: &&UavRecord| !self.failed.contains(&r.id) && r.last_heard.is_some();
        let tracked = self.uavs.values().filter(live).count();
        let freshest = self
            .uavs
            .values()
            .filter(live)
            .filter_map(|r| r.last_heard.map(|h| now.saturating_sub(h)))
            .min();
        let deaf = tracked >= 2 && freshest.is_some_and(|f| f > timeout / 2);
        match (deaf, self.deaf_since) {
            (true, None) => self.deaf_since = Some(now),
            (false, Some(_)) => {
                self.deaf_since = None;
                self.heard_again = Some(now);
            }
            _ => {}
        }
        let heard_again = self.heard_again;
        let silent: Vec<(u8, Duration)> = if deaf {
            Vec::new()
        } else {
            self.uavs
                .values()
                .filter(|r| !self.failed.contains(&r.id))
                .filter_map(|r| {
                    let heard = r.last_heard?;
                    let landed = r.state.as_ref().is_some_and(|s| {
                        s.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_LANDED)
                            || s.phase == LaeiPhase::LAEI_PHASE_LANDING
                    });
                    let age = now.saturating_sub(heard);
                    let counted = now.saturating_sub(heard.max(heard_again.unwrap_or(heard)));
                    (!landed && counted > timeout).then_some((r.id, age))
                })
                .collect()
        };
        for (id, age) in silent {
            self.fail(
                now,
                id,
                format!("no state for {:.1} s", age.as_secs_f64()),
                age.as_secs_f64(),
                &mut out,
            );
        }
        if now >= self.next_reassign {
            self.next_reassign = now + Duration::from_secs_f64(self.cfg.ms.reassign_period_s);
            self.resolve_stalls(now, &mut out);
            self.refine(now, &mut out);
            self.apply_eta_rules(now, &mut out);
        }
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + self.heartbeat_period();
            out.push(Output::Send(self.heartbeat()));
        }
        let resend_all = now >= self.next_resend;
        if resend_all {
            self.next_resend = now + Duration::from_secs_f64(self.cfg.ms.resend_s);
        }
        let resend = Duration::from_secs_f64(self.cfg.ms.resend_s);
        let ids: Vec<u8> = self.goals.keys().copied().collect();
        for id in ids {
            if self.failed.contains(&id) {
                continue;
            }
            let acked = self.acked.get(&id).copied().unwrap_or((0, 0)) >= (self.term, self.epoch);
            let rec = self.uavs.get(&id);
            let due = rec
                .and_then(|r| r.last_sent)
                .is_none_or(|t| now.saturating_sub(t) >= resend / 4);
            if resend_all || (!acked && due) {
                self.send_guidance(now, id, &mut out);
            }
        }
        out
    }

    fn heartbeat_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.cfg.ms.heartbeat_hz)
    }

    fn take_over(&mut self, now: Duration, silent: Duration, out: &mut Vec<Output>) {
        self.active = true;
        self.resumed = false;
        // Saturates: at u32::MAX a takeover keeps the term rather than wrapping to 0, which every
        // bridge would refuse as stale.
        self.term = self
            .term
            .max(self.peer.map(|p| p.1).unwrap_or(0))
            .saturating_add(1);
        self.peer = None;
        self.stats.takeovers += 1;
        // UAV states reach the standby directly, so its failure clocks are already right.
        let snapshot = self.snapshot();
        out.push(Output::Journal(snapshot.clone()));
        out.push(Output::Event(SupervisorEvent::TookOver {
            term: self.term,
            silent_s: silent.as_secs_f64(),
            epoch: snapshot.epoch,
            failed: snapshot.failed.iter().copied().collect(),
            goals: snapshot.goals,
        }));
        self.next_heartbeat = now;
        self.next_resend = now;
    }

    fn heartbeat(&self) -> MavMessage {
        let mut failed = [0u8; 32];
        for id in &self.failed {
            laei_proto::set_bit(&mut failed, *id);
        }
        MavMessage::LAEI_SUPERVISOR_HEARTBEAT(LAEI_SUPERVISOR_HEARTBEAT_DATA {
            term: self.term,
            epoch: self.epoch,
            failed,
            supervisor_id: self.cfg.sysid,
            role: match self.cfg.role {
                Role::Primary => LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_PRIMARY,
                Role::Backup => LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_BACKUP,
            },
            state: heartbeat_state(self.active),
            recoveries: self.recoveries.min(255) as u8,
            fleet_hash: self.cfg.fleet_hash,
        })
    }

    fn send_guidance(&mut self, now: Duration, id: u8, out: &mut Vec<Output>) {
        let Some(goal) = self.goals.get(&id).copied() else {
            return;
        };
        out.push(Output::Send(MavMessage::LAEI_GOAL_ASSIGNMENT(
            LAEI_GOAL_ASSIGNMENT_DATA {
                term: self.term,
                epoch: self.epoch,
                goal_x: goal.pos[0] as f32,
                goal_y: goal.pos[1] as f32,
                target_uav: id,
                goal_id: goal.id,
            },
        )));
        if let Some(e) = self.eta.get(&id) {
            out.push(Output::Send(eta_message(id, self.term, self.epoch, e)));
            self.stats.eta_sent += 1;
        }
        self.stats.assignments_sent += 1;
        if let Some(r) = self.uavs.get_mut(&id) {
            r.last_sent = Some(now);
        }
    }

    /// Whether any other UAV (operational or failed, at its last reported position) is within
    /// `radius` of `p`.
    fn uav_near(&self, id: u8, p: VmasPos, radius: f64) -> bool {
        self.uavs
            .values()
            .any(|r| r.id != id && r.pos().is_some_and(|q| q.distance(p) <= radius))
    }

    /// Operational UAVs with a known position, in id order.
    fn operational(&self) -> Vec<(u8, VmasPos)> {
        self.uavs
            .values()
            .filter(|r| !self.failed.contains(&r.id) && self.goals.contains_key(&r.id))
            .filter_map(|r| Some((r.id, r.pos()?)))
            .collect()
    }

    fn fail(
        &mut self,
        now: Duration,
        id: u8,
        reason: String,
        silent_s: f64,
        out: &mut Vec<Output>,
    ) {
        if !self.failed.insert(id) {
            return;
        }
        self.stats.detections += 1;
        out.push(Output::Event(SupervisorEvent::UavFailed {
            id,
            reason,
            silent_s,
        }));
        let ops = self.operational();
        // The goal set before this failure: every UAV that had a goal and was not failed before.
        let before: Vec<u8> = self
            .goals
            .keys()
            .copied()
            .filter(|g| *g == id || !self.failed.contains(g))
            .collect();
        let goals_before: Vec<VmasPos> = before
            .iter()
            .filter_map(|g| self.goals.get(g).map(Goal::vmas))
            .collect();
        let failed_idx: Vec<usize> = before
            .iter()
            .enumerate()
            .filter(|(_, g)| **g == id)
            .map(|(i, _)| i)
            .collect();
        self.goals.remove(&id);
        self.epoch = self.epoch.saturating_add(1);
        if ops.is_empty() {
            out.push(Output::Journal(self.snapshot()));
            return;
        }
        let positions: Vec<VmasPos> = ops.iter().map(|(_, p)| *p).collect();
        let params = RecoveryParams {
            r: self.cfg.ms.coverage_r,
            ..RecoveryParams::default()
        };
        match recover(
            &positions,
            &goals_before,
            &failed_idx,
            &params,
            &mut self.rng,
        ) {
            Ok(plan) => {
                let [x0, y0, x1, y1] = self.cfg.bounds;
                let m = self.cfg.goal_radius;
                for (i, (uav, pos)) in ops.iter().enumerate() {
                    let Some(g) = plan
                        .assignment
                        .get(i)
                        .and_then(|j| plan.goals.get(*j).map(|p| (*j, *p)))
                    else {
                        continue;
                    };
                    let p = [g.1.x.clamp(x0 + m, x1 - m), g.1.y.clamp(y0 + m, y1 - m)];
                    self.goals.insert(
                        *uav,
                        Goal {
                            id: g.0 as u8,
                            pos: p,
                        },
                    );
                    if let Some(r) = self.uavs.get_mut(uav) {
                        r.assigned_distance = pos.distance(VmasPos::new(p[0], p[1]));
                    }
                }
                self.recoveries += 1;
                self.stats.recoveries += 1;
                self.recovering_until = Some(now + Duration::from_secs(30));
                out.push(Output::Event(SupervisorEvent::Recovery {
                    failed: vec![id],
                    operational: ops.iter().map(|(u, _)| *u).collect(),
                    coverage_before: plan.coverage_before,
                    coverage_after: plan.coverage_after_perturbation,
                    goals: self.goals.clone(),
                }));
            }
            Err(e) => {
                tracing::warn!("recovery after UAV {id} failed: {e}; survivors keep their goals");
            }
        }
        self.apply_eta_rules_inner(now);
        out.push(Output::Journal(self.snapshot()));
        let ids: Vec<u8> = ops.iter().map(|(u, _)| *u).collect();
        for u in ids {
            self.send_guidance(now, u, out);
        }
    }

    /// One pairwise-exchange pass over the operational UAVs (but a pair a stall swap holds).
    fn refine(&mut self, now: Duration, out: &mut Vec<Output>) {
        let mut ops = self.operational();
        ops.retain(|(u, _)| !self.stalls.held(*u, now));
        if ops.len() < 2 {
            return;
        }
        let positions: Vec<VmasPos> = ops.iter().map(|(_, p)| *p).collect();
        let goals: Vec<Goal> = ops
            .iter()
            .filter_map(|(u, _)| self.goals.get(u).copied())
            .collect();
        if goals.len() != ops.len() {
            return;
        }
        let gp: Vec<VmasPos> = goals.iter().map(Goal::vmas).collect();
        let mut assignment: Vec<usize> = (0..ops.len()).collect();
        let eps = self.cfg.base_eta.tau_reassign.max(1e-6);
        let Ok(before) = total_cost(&positions, &gp, &assignment) else {
            return;
        };
        let Ok(swaps) = pairwise_exchange_round(&positions, &gp, &mut assignment, eps) else {
            return;
        };
        if swaps == 0 {
            return;
        }
        let after = total_cost(&positions, &gp, &assignment).unwrap_or(before);
        for (i, (u, p)) in ops.iter().enumerate() {
            if let Some(g) = goals.get(assignment[i]) {
                self.set_goal(*u, *g, *p);
            }
        }
        let event = SupervisorEvent::Reassigned {
            swaps,
            cost_before: before,
            cost_after: after,
        };
        self.reassigned(now, event, &ops, out);
    }

    /// `id` flies to `g` from `pos` (its progress is counted from there).
    fn set_goal(&mut self, id: u8, g: Goal, pos: VmasPos) {
        self.goals.insert(id, g);
        if let Some(r) = self.uavs.get_mut(&id) {
            r.assigned_distance = pos.distance(g.vmas());
        }
    }

    /// A reassignment made by the supervisor itself (the pairwise exchange, a stall swap): a new
    /// epoch, journalled before `event` and the guidance to every UAV of `ops`.
    fn reassigned(
        &mut self,
        now: Duration,
        event: SupervisorEvent,
        ops: &[(u8, VmasPos)],
        out: &mut Vec<Output>,
    ) {
        self.epoch = self.epoch.saturating_add(1);
        self.stats.reassignments += 1;
        out.push(Output::Journal(self.snapshot()));
        out.push(Output::Event(event));
        for (u, _) in ops {
            self.send_guidance(now, *u, out);
        }
    }

    /// Finds the stalled UAVs (see [`stall`]): each swaps goals with the nearest parked
    /// neighbour if it has one, else it is left to η rule R6.
    fn resolve_stalls(&mut self, now: Duration, out: &mut Vec<Output>) {
        // Only UAVs flying the mission: one on the ground, priming, climbing or landing is not
        // making horizontal progress and is not stalled (nor a parked neighbour to swap with).
        let in_mission = |s: &Self, u: u8| {
            s.uavs
                .get(&u)
                .and_then(|r| r.state.as_ref())
                .is_some_and(|st| st.phase == LaeiPhase::LAEI_PHASE_MISSION)
        };
        let all = self.operational();
        for (u, _) in &all {
            if !in_mission(self, *u) {
                self.stalls.reset(*u);
            }
        }
        let ops: Vec<(u8, VmasPos)> = all
            .into_iter()
            .filter(|(u, _)| in_mission(self, *u))
            .collect();
        let radius = self.cfg.goal_radius;
        let dist = |s: &Self, u: u8, p: VmasPos| {
            s.goals
                .get(&u)
                .map_or(f64::INFINITY, |g| p.distance(g.vmas()))
        };
        let stalled: Vec<(u8, VmasPos)> = ops
            .iter()
            .filter(|(u, p)| {
                let d = dist(self, *u, *p);
                self.stalls.observe(now, *u, d, radius)
            })
            .copied()
            .collect();
        self.squeezed.clear();
        let near = stall::PARKED_NEAR * self.cfg.base_eta.alpha_safe;
        for (u, p) in stalled {
            if self.stalls.held(u, now) {
                continue;
            }
            let partner = ops
                .iter()
                .filter(|(v, q)| {
                    *v != u
                        && !self.stalls.held(*v, now)
                        && dist(self, *v, *q) <= radius
                        && p.distance(*q) <= near
                })
                .min_by(|a, b| p.distance(a.1).total_cmp(&p.distance(b.1)))
                .copied();
            let Some((v, q)) = partner else {
                // R6 squeezes past the static world only (an obstacle, the geofence): with
                // another UAV within reach, the squeeze would bring two airframes inside the
                // fleet's α_safe, so a stall in traffic is left to clear (or to the bridge's
                // own stall escape, which keeps α_safe).
                if !self.uav_near(u, p, near) {
                    self.squeezed.insert(u);
                }
                continue;
            };
            let (Some(gu), Some(gv)) = (self.goals.get(&u).copied(), self.goals.get(&v).copied())
            else {
                continue;
            };
            self.set_goal(u, gv, p);
            self.set_goal(v, gu, q);
            for id in [u, v] {
                self.stalls.reset(id);
                self.stalls.hold(id, now + stall::SWAP_HOLD);
            }
            // Everyone hears the new epoch (an assignment is acknowledged per epoch).
            let event = SupervisorEvent::StallSwap {
                stalled: u,
                parked: v,
            };
            self.reassigned(now, event, &ops, out);
        }
    }

    fn apply_eta_rules(&mut self, now: Duration, out: &mut Vec<Output>) {
        let changed = self.apply_eta_rules_inner(now);
        if changed.is_empty() {
            return;
        }
        out.push(Output::Journal(self.snapshot()));
        for id in changed {
            if let Some(e) = self.eta.get(&id) {
                out.push(Output::Send(eta_message(id, self.term, self.epoch, e)));
                self.stats.eta_sent += 1;
            }
        }
    }

    /// Recomputes η for every operational UAV; returns those whose η changed.
    fn apply_eta_rules_inner(&mut self, now: Duration) -> Vec<u8> {
        let ops = self.operational();
        let recovering = self.recovering_until.is_some_and(|t| now < t);
        // No rule takes α_safe (centre to centre between UAVs) to where two discs could touch:
        // at least 2.5 UAV radii, or the mission's own α_safe if that is smaller.
        let mut bounds = eta::EtaBounds::default();
        bounds.min.alpha_safe = bounds
            .min
            .alpha_safe
            .max((2.5 * self.cfg.uav_radius).min(self.cfg.base_eta.alpha_safe));
        let mut changed = Vec::new();
        for (id, p) in &ops {
            let cur = self.eta.get(id).copied().unwrap_or(self.cfg.base_eta);
            let near = ops
                .iter()
                .filter(|(o, q)| o != id && p.distance(*q) < 2.0 * self.cfg.base_eta.alpha_safe)
                .count();
            let rec = self.uavs.get(id);
            let link = rec
                .and_then(|r| r.state.as_ref())
                .map(|s| f64::from(s.link_quality).clamp(0.0, 100.0) / 100.0)
                .unwrap_or(1.0);
            let progress = match (rec, self.goals.get(id)) {
                (Some(r), Some(g)) if r.assigned_distance > 1e-9 => {
                    (1.0 - p.distance(g.vmas()) / r.assigned_distance).clamp(0.0, 1.0)
                }
                (_, Some(g)) => f64::from(u8::from(p.distance(g.vmas()) <= self.cfg.goal_radius)),
                _ => 0.0,
            };
            let ctx = UavContext {
                link_quality: link,
                neighbours_within_2_alpha: near,
                progress,
                failures_in_swarm: self.failed.len(),
                recovering,
                stalled: self.squeezed.contains(id),
            };
            let Ok(next) = eta::recommend_with_bounds(&self.cfg.base_eta, &ctx, &bounds) else {
                continue;
            };
            let differs = cur
                .to_array()
                .iter()
                .zip(next.to_array())
                .any(|(a, b)| (a - b).abs() > 1e-3 * a.abs().max(1e-3));
            if differs {
                self.eta.insert(*id, next);
                changed.push(*id);
            }
        }
        changed
    }
}

fn eta_message(id: u8, term: u32, epoch: u32, e: &Eta) -> MavMessage {
    laei_proto::eta::to_message(id, term, epoch, e)
}

//! What the bridge obeys from the supervisors (sans-IO): the leader, the assignment, η and
//! operator commands.
//!
//! * **Leader**: the active supervisor with the highest term heard within `τ_comm` (ties: the
//!   lower system id). A heartbeat with a higher term re-associates at once; when the leader has
//!   been silent for `τ_comm`, any active supervisor heard next becomes leader.
//! * **Assignment**: only from the leader, for this UAV, in `(term, epoch)` order. A newer one is
//!   checked (finite, inside the geofence) and obeyed; the same one again is acknowledged again;
//!   an older one is refused as stale. Every refusal is acknowledged with its reason, counted and
//!   logged.
//! * **η**: from the leader, for this UAV or all, each entry inside [`Guidance::MIN`] ..
//!   [`Guidance::MAX`]; otherwise refused.
//! * **Fallback**: without a valid message from the leader for `τ_comm` the bridge flies on with
//!   the last valid assignment and η (its state says FALLBACK) and keeps exchanging state.

use laei_config::Guidance;
use laei_proto::dialect::*;
use laei_transforms::VmasPos;
use std::time::Duration;

/// The goal being flown to and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assignment {
    pub term: u32,
    pub epoch: u32,
    pub goal_id: u8,
    pub goal: VmasPos,
}

/// Why a piece of guidance was not obeyed.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    NotLeader { from: u8, leader: Option<u8> },
    Stale { got: (u32, u32), have: (u32, u32) },
    OutOfGeofence { x: f64, y: f64 },
    Invalid(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::NotLeader { from, leader: None } => {
                write!(f, "from supervisor {from}, before any leader's heartbeat")
            }
            Refusal::NotLeader {
                from,
                leader: Some(l),
            } => write!(f, "from supervisor {from}, not the leader ({l})"),
            Refusal::Stale { got, have } => {
                write!(f, "stale: (term, epoch) {got:?} is not newer than {have:?}")
            }
            Refusal::OutOfGeofence { x, y } => {
                write!(f, "goal ({x:.3}, {y:.3}) outside the geofence")
            }
            Refusal::Invalid(why) => f.write_str(why),
        }
    }
}

impl Refusal {
    pub fn ack_result(&self) -> LaeiAckResult {
        match self {
            Refusal::Stale { .. } | Refusal::NotLeader { .. } => {
                LaeiAckResult::LAEI_ACK_RESULT_STALE
            }
            Refusal::OutOfGeofence { .. } => LaeiAckResult::LAEI_ACK_RESULT_OUT_OF_GEOFENCE,
            Refusal::Invalid(_) => LaeiAckResult::LAEI_ACK_RESULT_INVALID,
        }
    }
}

/// What one piece of guidance did.
#[derive(Debug, Clone, PartialEq)]
#[must_use = "an outcome is answered (wire::guidance_ack) or reported, not dropped"]
pub enum Outcome {
    /// Nothing to do (not for us, or a duplicate heartbeat).
    None,
    /// A new leader: (term, system id, previous leader).
    Associated {
        term: u32,
        sysid: u8,
        previous: Option<u8>,
    },
    Obeyed,
    /// The same guidance again (acknowledged again, nothing changes).
    Duplicate,
    Refused(Refusal),
}

/// Counters of guidance handling.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GuidanceStats {
    pub assignments: u64,
    pub eta_updates: u64,
    pub commands: u64,
    pub refused_stale: u64,
    pub refused_geofence: u64,
    pub refused_invalid: u64,
    pub refused_not_leader: u64,
    pub reassociations: u64,
    pub fallbacks: u64,
}

#[derive(Debug, Clone)]
pub struct GuidanceState {
    id: u8,
    bounds: [f64; 4],
    leader: Option<(u8, u32)>,
    last_from_leader: Option<Duration>,
    assignment: Assignment,
    eta: Guidance,
    last_command_seq: Option<(u32, u32)>,
    in_fallback: bool,
    stats: GuidanceStats,
    /// The fleet-file hash in the leader's last heartbeat (0: it sends none).
    leader_fleet_hash: u32,
    /// The system ids that may lead (the fleet file's supervisors); empty: any.
    supervisors: Vec<u8>,
    /// The leader's last heartbeat lists this UAV as failed: its goal went to the others, so it
    /// holds where it is until reinstated rather than fly into a goal another UAV now holds.
    marked_failed: bool,
}

impl GuidanceState {
    /// Starts with the fleet file's goal (epoch 0) and `[guidance]` η, in fallback until a
    /// supervisor is heard.
    pub fn new(id: u8, goal: VmasPos, eta: Guidance, bounds: [f64; 4]) -> Self {
        Self {
            id,
            bounds,
            leader: None,
            last_from_leader: None,
            assignment: Assignment {
                term: 0,
                epoch: 0,
                goal_id: 255,
                goal,
            },
            eta,
            last_command_seq: None,
            in_fallback: true,
            stats: GuidanceStats::default(),
            leader_fleet_hash: 0,
            supervisors: Vec::new(),
            marked_failed: false,
        }
    }

    /// Only these system ids may lead (`[mothership]` primary and backup): a heartbeat or
    /// guidance from any other id is refused and counted, whatever its term.
    pub fn with_supervisors(mut self, ids: &[u8]) -> Self {
        self.supervisors = ids.to_vec();
        self
    }

    fn may_lead(&self, id: u8) -> bool {
        self.supervisors.is_empty() || self.supervisors.contains(&id)
    }

    pub fn assignment(&self) -> Assignment {
        self.assignment
    }
    pub fn eta(&self) -> Guidance {
        self.eta
    }
    pub fn leader(&self) -> Option<(u8, u32)> {
        self.leader
    }
    pub fn stats(&self) -> GuidanceStats {
        self.stats
    }
    /// Time since the last valid message from the leader.
    pub fn age(&self, now: Duration) -> Option<Duration> {
        self.last_from_leader.map(|t| now.saturating_sub(t))
    }

    fn tau_comm(&self) -> Duration {
        Duration::from_secs_f64(self.eta.tau_comm.max(0.0))
    }

    /// Guided (fresh guidance from a leader) or fallback; returns `Some(new_state)` when it
    /// changes (`true` = now in fallback).
    pub fn poll(&mut self, now: Duration) -> Option<bool> {
        let fallback = self.age(now).is_none_or(|a| a > self.tau_comm());
        if fallback == self.in_fallback {
            return None;
        }
        self.in_fallback = fallback;
        if fallback {
            self.stats.fallbacks += 1;
        }
        Some(fallback)
    }

    pub fn in_fallback(&self) -> bool {
        self.in_fallback
    }

    /// The leader's fleet-file hash, while a leader is heard (0: it sends none).
    pub fn leader_fleet_hash(&self, now: Duration) -> Option<u32> {
        self.leader_fresh(now).then_some(self.leader_fleet_hash)
    }

    /// A leader heard within τ_comm.
    pub fn leader_fresh(&self, now: Duration) -> bool {
        self.leader.is_some() && self.age(now).is_some_and(|a| a <= self.tau_comm())
    }

    /// A supervisor heartbeat.
    pub fn on_heartbeat(
        &mut self,
        now: Duration,
        from: u8,
        h: &LAEI_SUPERVISOR_HEARTBEAT_DATA,
    ) -> Outcome {
        if h.state != LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE {
            return Outcome::None;
        }
        if !self.may_lead(from) {
            self.stats.refused_not_leader += 1;
            return Outcome::None;
        }
        match self.leader {
            // A lower term from the leader's id refreshes nothing: a rogue that took the
            // primary's id with a higher term is not kept alive by the real primary's heartbeats,
            // it ages out after τ_comm unless it keeps talking.
            Some((id, term)) if id == from && h.term < term && self.leader_fresh(now) => {
                Outcome::None
            }
            Some((id, term)) if id == from && h.term >= term => {
                self.last_from_leader = Some(now);
                self.leader_fleet_hash = h.fleet_hash;
                self.marked_failed = listed(&h.failed, self.id);
                if h.term > term {
                    self.leader = Some((id, h.term));
                }
                Outcome::None
            }
            current => {
                let better = match current {
                    None => true,
                    Some((id, term)) => {
                        h.term > term || (h.term == term && from < id) || !self.leader_fresh(now)
                    }
                };
                if !better {
                    return Outcome::None;
                }
                self.leader = Some((from, h.term));
                self.last_from_leader = Some(now);
                self.leader_fleet_hash = h.fleet_hash;
                self.marked_failed = listed(&h.failed, self.id);
                self.stats.reassociations += 1;
                Outcome::Associated {
                    term: h.term,
                    sysid: from,
                    previous: current.map(|c| c.0),
                }
            }
        }
    }

    fn check_leader(&mut self, from: u8, term: u32) -> Result<(), Refusal> {
        match self.leader {
            Some((id, t)) if id == from && term == t => Ok(()),
            leader => {
                self.stats.refused_not_leader += 1;
                Err(Refusal::NotLeader {
                    from,
                    leader: leader.map(|l| l.0),
                })
            }
        }
    }

    /// A goal assignment (any target; others' are ignored).
    pub fn on_assignment(
        &mut self,
        now: Duration,
        from: u8,
        a: &LAEI_GOAL_ASSIGNMENT_DATA,
    ) -> Outcome {
        if a.target_uav != self.id {
            return Outcome::None;
        }
        if let Err(r) = self.check_leader(from, a.term) {
            return Outcome::Refused(r);
        }
        self.last_from_leader = Some(now);
        let have = (self.assignment.term, self.assignment.epoch);
        let got = (a.term, a.epoch);
        let (x, y) = (f64::from(a.goal_x), f64::from(a.goal_y));
        if got == have {
            return Outcome::Duplicate;
        }
        if got < have {
            self.stats.refused_stale += 1;
            return Outcome::Refused(Refusal::Stale { got, have });
        }
        if !x.is_finite() || !y.is_finite() {
            self.stats.refused_invalid += 1;
            return Outcome::Refused(Refusal::Invalid("goal is not finite".into()));
        }
        let [x0, y0, x1, y1] = self.bounds;
        if x < x0 || x > x1 || y < y0 || y > y1 {
            self.stats.refused_geofence += 1;
            return Outcome::Refused(Refusal::OutOfGeofence { x, y });
        }
        self.assignment = Assignment {
            term: a.term,
            epoch: a.epoch,
            goal_id: a.goal_id,
            goal: VmasPos::new(x, y),
        };
        self.stats.assignments += 1;
        Outcome::Obeyed
    }

    /// An η update.
    pub fn on_eta(&mut self, now: Duration, from: u8, e: &LAEI_ETA_DATA) -> Outcome {
        if e.target_uav != self.id && e.target_uav != 0 {
            return Outcome::None;
        }
        if let Err(r) = self.check_leader(from, e.term) {
            return Outcome::Refused(r);
        }
        self.last_from_leader = Some(now);
        let v = laei_proto::eta::from_wire(e);
        if let Err(why) = v.check_bounds() {
            self.stats.refused_invalid += 1;
            return Outcome::Refused(Refusal::Invalid(why));
        }
        // f32 on the wire: compare at its precision.
        let same = v
            .to_array()
            .iter()
            .zip(self.eta.to_array())
            .all(|(a, b)| (*a as f32) == (b as f32));
        if same {
            return Outcome::Duplicate;
        }
        self.eta = v;
        self.stats.eta_updates += 1;
        Outcome::Obeyed
    }

    /// The leader's last heartbeat lists this UAV as failed (see the field).
    pub fn marked_failed(&self) -> bool {
        self.marked_failed
    }

    /// A mission command for us from the leader: [`CommandIn::New`] the first time its
    /// (term, sequence) is seen, [`CommandIn::Again`] for a copy of the last one (the supervisor
    /// sends three; each is answered, so one lost answer does not leave the operator guessing);
    /// `None` when it is not ours, not the leader's, or older.
    pub fn on_command(
        &mut self,
        now: Duration,
        from: u8,
        c: &LAEI_MISSION_COMMAND_DATA,
    ) -> Option<CommandIn> {
        if c.target_uav != self.id && c.target_uav != 0 {
            return None;
        }
        if self.check_leader(from, c.term).is_err() {
            return None;
        }
        self.last_from_leader = Some(now);
        match self.last_command_seq {
            Some(last) if (c.term, c.seq) == last => return Some(CommandIn::Again),
            Some(last) if (c.term, c.seq) < last => return None,
            _ => {}
        }
        self.last_command_seq = Some((c.term, c.seq));
        self.stats.commands += 1;
        Some(CommandIn::New(c.command))
    }
}

/// Whether `id` is set in a heartbeat's failed bitmask ([`laei_proto::bits`]).
fn listed(failed: &[u8; 32], id: u8) -> bool {
    laei_proto::bits(failed).contains(&id)
}

/// What [`GuidanceState::on_command`] makes of a mission command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandIn {
    New(LaeiCommand),
    /// A copy of the last command: answer it as the first was answered.
    Again,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    fn g() -> GuidanceState {
        GuidanceState::new(
            3,
            VmasPos::new(1.0, 0.0),
            Guidance::default(),
            [-1.5, -1.5, 1.5, 1.5],
        )
    }

    fn hb(term: u32) -> LAEI_SUPERVISOR_HEARTBEAT_DATA {
        LAEI_SUPERVISOR_HEARTBEAT_DATA {
            term,
            epoch: 0,
            failed: [0; 32],
            supervisor_id: 0,
            role: LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_PRIMARY,
            state: LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE,
            recoveries: 0,
            fleet_hash: 0,
        }
    }

    fn assign(term: u32, epoch: u32, x: f32, y: f32) -> LAEI_GOAL_ASSIGNMENT_DATA {
        LAEI_GOAL_ASSIGNMENT_DATA {
            term,
            epoch,
            goal_x: x,
            goal_y: y,
            target_uav: 3,
            goal_id: 1,
        }
    }

    #[test]
    fn obeys_in_term_and_epoch_order_and_refuses_the_rest_with_a_reason() {
        let mut s = g();
        assert!(s.in_fallback());
        assert!(matches!(
            s.on_heartbeat(ms(0), 250, &hb(1)),
            Outcome::Associated {
                term: 1,
                sysid: 250,
                ..
            }
        ));
        assert_eq!(s.poll(ms(10)), Some(false), "guided");
        assert_eq!(
            s.on_assignment(ms(20), 250, &assign(1, 2, 0.5, 0.5)),
            Outcome::Obeyed
        );
        assert_eq!(
            s.on_assignment(ms(30), 250, &assign(1, 2, 0.5, 0.5)),
            Outcome::Duplicate
        );
        assert!(matches!(
            s.on_assignment(ms(40), 250, &assign(1, 1, 0.0, 0.0)),
            Outcome::Refused(Refusal::Stale { .. })
        ));
        assert!(matches!(
            s.on_assignment(ms(50), 250, &assign(1, 3, 9.0, 0.0)),
            Outcome::Refused(Refusal::OutOfGeofence { .. })
        ));
        assert!(matches!(
            s.on_assignment(ms(60), 250, &assign(1, 4, f32::NAN, 0.0)),
            Outcome::Refused(Refusal::Invalid(_))
        ));
        // Another supervisor with the same term is not the leader.
        assert!(matches!(
            s.on_assignment(ms(70), 251, &assign(1, 9, 0.1, 0.1)),
            Outcome::Refused(Refusal::NotLeader { .. })
        ));
        assert_eq!(s.assignment().goal, VmasPos::new(0.5, 0.5));
        let st = s.stats();
        assert_eq!(
            (
                st.refused_stale,
                st.refused_geofence,
                st.refused_invalid,
                st.refused_not_leader
            ),
            (1, 1, 1, 1)
        );
    }

    #[test]
    fn re_associates_to_a_higher_term_and_falls_back_after_tau_comm() {
        let mut s = g();
        let _ = s.on_heartbeat(ms(0), 250, &hb(1));
        s.poll(ms(0));
        // A lower-term heartbeat from another supervisor changes nothing while the leader is fresh.
        assert_eq!(s.on_heartbeat(ms(100), 251, &hb(0)), Outcome::None);
        assert!(matches!(
            s.on_heartbeat(ms(200), 251, &hb(2)),
            Outcome::Associated {
                term: 2,
                sysid: 251,
                previous: Some(250)
            }
        ));
        // The old leader's guidance is now refused.
        assert!(matches!(
            s.on_assignment(ms(300), 250, &assign(1, 5, 0.2, 0.2)),
            Outcome::Refused(_)
        ));
        assert_eq!(
            s.on_assignment(ms(300), 251, &assign(2, 1, 0.2, 0.2)),
            Outcome::Obeyed
        );
        // Silence for τ_comm (2 s): fallback with the last assignment and η.
        assert_eq!(s.poll(ms(2000)), None);
        assert_eq!(s.poll(ms(2400)), Some(true));
        assert!(s.assignment().goal.distance(VmasPos::new(0.2, 0.2)) < 1e-6);
        // After fallback any active supervisor may lead again.
        assert!(matches!(
            s.on_heartbeat(ms(3000), 250, &hb(1)),
            Outcome::Associated { term: 1, .. }
        ));
        assert_eq!(s.poll(ms(3000)), Some(false));
    }

    #[test]
    fn only_the_fleets_supervisors_lead() {
        let mut s = g().with_supervisors(&[250, 251]);
        // A rogue id with any term is not a leader, and its guidance is refused.
        assert_eq!(s.on_heartbeat(ms(0), 66, &hb(u32::MAX)), Outcome::None);
        assert_eq!(s.leader(), None);
        assert!(matches!(
            s.on_assignment(ms(10), 66, &assign(u32::MAX, 1, 0.1, 0.1)),
            Outcome::Refused(Refusal::NotLeader { .. })
        ));
        assert!(matches!(
            s.on_heartbeat(ms(20), 250, &hb(1)),
            Outcome::Associated { sysid: 250, .. }
        ));
        assert_eq!(s.stats().refused_not_leader, 2);
    }

    #[test]
    fn a_rogue_on_the_primarys_id_is_not_kept_alive_by_the_real_primary() {
        let mut s = g().with_supervisors(&[250, 251]);
        let _ = s.on_heartbeat(ms(0), 250, &hb(1));
        s.poll(ms(0));
        // A rogue takes id 250 with term 2 (unsigned link), then goes quiet.
        let _ = s.on_heartbeat(ms(100), 250, &hb(2));
        assert_eq!(s.leader(), Some((250, 2)));
        // The real primary's term-1 heartbeats do not refresh the rogue's leadership...
        for t in (200..2100).step_by(100) {
            assert_eq!(s.on_heartbeat(ms(t), 250, &hb(1)), Outcome::None);
        }
        // ...so it ages out after τ_comm (2 s) and the real primary leads again, with its term.
        assert!(matches!(
            s.on_heartbeat(ms(2400), 250, &hb(1)),
            Outcome::Associated {
                term: 1,
                sysid: 250,
                ..
            }
        ));
        assert_eq!(
            s.on_assignment(ms(2500), 250, &assign(1, 1, 0.2, 0.2)),
            Outcome::Obeyed
        );
    }

    #[test]
    fn eta_out_of_range_is_refused() {
        let mut s = g();
        let _ = s.on_heartbeat(ms(0), 250, &hb(1));
        let mut e = LAEI_ETA_DATA {
            term: 1,
            epoch: 0,
            alpha_safe: 0.2,
            alpha_avoid: 1.0,
            v_max: 0.25,
            tau_comm: 2.0,
            tau_reassign: 0.05,
            rho_recover: 0.0,
            target_uav: 0,
        };
        assert_eq!(s.on_eta(ms(10), 250, &e), Outcome::Obeyed);
        assert!((s.eta().v_max - 0.25).abs() < 1e-6);
        e.v_max = 50.0;
        assert!(
            matches!(s.on_eta(ms(20), 250, &e), Outcome::Refused(Refusal::Invalid(w)) if w.contains("v_max"))
        );
        e.v_max = f32::NAN;
        assert!(matches!(s.on_eta(ms(30), 250, &e), Outcome::Refused(_)));
        assert!(
            (s.eta().v_max - 0.25).abs() < 1e-6,
            "the last valid eta stays"
        );
    }

    #[test]
    fn a_uav_the_leader_lists_as_failed_knows_it_until_the_leader_clears_it() {
        let mut s = g();
        let mut h = hb(1);
        let _ = s.on_heartbeat(ms(0), 250, &h);
        assert!(!s.marked_failed());
        h.failed[0] = 1 << 3; // UAV 3
        let _ = s.on_heartbeat(ms(100), 250, &h);
        assert!(s.marked_failed());
        h.failed[0] = 1 << 2; // another UAV: not us
        let _ = s.on_heartbeat(ms(200), 250, &h);
        assert!(!s.marked_failed());
        // A supervisor that is not the leader (a lower term) does not mark us.
        let mut other = hb(0);
        other.failed[0] = 1 << 3;
        let _ = s.on_heartbeat(ms(300), 77, &other);
        assert!(!s.marked_failed());
    }
}

//! The supervisor in the evaluation loop: the mothership's sans-IO [`Supervisor`] and, per UAV,
//! the bridge's [`GuidanceState`], exchanging the swarm link's real messages on the episode's
//! clock. Each step every live UAV sends its `LAEI_UAV_STATE` (10 Hz, as the bridge) and its
//! acknowledgements; the supervisor's heartbeats, assignments and η reach the UAVs one step
//! later. A failed UAV says nothing more, so the supervisor finds it by silence, as it would.

use laei_bridge::guidance::{GuidanceState, Outcome};
use laei_config::{Fleet, Guidance};
use laei_mothership::supervisor::{Output, Role, Supervisor, SupervisorConfig, SupervisorEvent};
use laei_policy::observation::Body;
use laei_proto::dialect::*;
use laei_transforms::VmasPos;
use std::time::Duration;

#[derive(Debug)]
pub struct SupervisedLoop {
    sup: Supervisor,
    uavs: Vec<GuidanceState>,
    ids: Vec<u8>,
    goal_radius: f64,
    to_uavs: Vec<MavMessage>,
    to_sup: Vec<(u8, MavMessage)>,
    pub events: Vec<(f64, SupervisorEvent)>,
}

impl SupervisedLoop {
    pub fn new(fleet: &Fleet) -> Self {
        let cfg = SupervisorConfig::from_fleet(fleet, Role::Primary);
        let ids: Vec<u8> = fleet
            .uavs
            .iter()
            .map(|u| u8::try_from(u.id).unwrap_or(u8::MAX))
            .collect();
        let uavs = fleet
            .uavs
            .iter()
            .zip(&ids)
            .map(|(u, id)| GuidanceState::new(*id, u.goal(), fleet.guidance, fleet.mission.bounds))
            .collect();
        Self {
            sup: Supervisor::new(cfg),
            uavs,
            ids,
            goal_radius: fleet.mission.goal_radius,
            to_uavs: Vec::new(),
            to_sup: Vec::new(),
            events: Vec::new(),
        }
    }

    pub fn goal(&self, i: usize) -> Option<VmasPos> {
        self.uavs.get(i).map(|g| g.assignment().goal)
    }

    pub fn eta(&self, i: usize) -> Option<Guidance> {
        self.uavs.get(i).map(GuidanceState::eta)
    }

    /// One step at `now`: deliver what is in flight, publish states, run the supervisor.
    pub fn step(&mut self, now: Duration, bodies: &[Body], alive: &[bool]) {
        let sid = self.sup.sysid();
        let delivered = std::mem::take(&mut self.to_uavs);
        for (i, g) in self.uavs.iter_mut().enumerate() {
            if !alive.get(i).copied().unwrap_or(false) {
                continue;
            }
            let own = self.ids[i];
            for m in &delivered {
                let (outcome, msgid, term, epoch) = match m {
                    MavMessage::LAEI_SUPERVISOR_HEARTBEAT(h) => {
                        g.on_heartbeat(now, sid, h);
                        continue;
                    }
                    MavMessage::LAEI_GOAL_ASSIGNMENT(a) if a.target_uav == own => (
                        g.on_assignment(now, sid, a),
                        laei_proto::ids::GOAL_ASSIGNMENT,
                        a.term,
                        a.epoch,
                    ),
                    MavMessage::LAEI_ETA(e) => {
                        (g.on_eta(now, sid, e), laei_proto::ids::ETA, e.term, e.epoch)
                    }
                    _ => continue,
                };
                let result = match outcome {
                    Outcome::Obeyed | Outcome::Duplicate => LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED,
                    Outcome::Refused(r) => r.ack_result(),
                    _ => continue,
                };
                self.to_sup.push((
                    own,
                    MavMessage::LAEI_ACK(LAEI_ACK_DATA {
                        acked_msgid: msgid,
                        term,
                        epoch,
                        uav_id: own,
                        result,
                    }),
                ));
            }
            g.poll(now);
            let Some(b) = bodies.get(i) else { continue };
            let a = g.assignment();
            let mut flags = LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL
                | LaeiUavFlags::LAEI_UAV_FLAGS_OFFBOARD
                | LaeiUavFlags::LAEI_UAV_FLAGS_ARMED
                | LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK;
            if g.in_fallback() {
                flags |= LaeiUavFlags::LAEI_UAV_FLAGS_FALLBACK;
            }
            if b.pos.distance(a.goal) < self.goal_radius {
                flags |= LaeiUavFlags::LAEI_UAV_FLAGS_GOAL_REACHED;
            }
            let age = g
                .age(now)
                .map(|a| (a.as_secs_f64() * 10.0).min(65534.0) as u16)
                .unwrap_or(u16::MAX);
            self.to_sup.push((
                own,
                MavMessage::LAEI_UAV_STATE(LAEI_UAV_STATE_DATA {
                    time_boot_ms: now.as_millis().min(u128::from(u32::MAX)) as u32,
                    x: b.pos.x as f32,
                    y: b.pos.y as f32,
                    vx: b.vel.x as f32,
                    vy: b.vel.y as f32,
                    goal_x: a.goal.x as f32,
                    goal_y: a.goal.y as f32,
                    term: a.term,
                    epoch: a.epoch,
                    flags,
                    guidance_age_ds: age,
                    uav_id: own,
                    goal_id: a.goal_id,
                    phase: LaeiPhase::LAEI_PHASE_MISSION,
                    battery_remaining: 100,
                    link_quality: 100,
                    ..Default::default()
                }),
            ));
        }
        let mut outs = Vec::new();
        for (from, m) in std::mem::take(&mut self.to_sup) {
            outs.extend(self.sup.on_message(now, from, &m));
        }
        outs.extend(self.sup.tick(now));
        for o in outs {
            match o {
                Output::Send(m) => self.to_uavs.push(m),
                Output::Event(e) => self.events.push((now.as_secs_f64(), e)),
                Output::Journal(_) => {}
            }
        }
    }
}

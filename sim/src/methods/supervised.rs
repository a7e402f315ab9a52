//! The supervisor in the evaluation loop: the mothership's sans-IO [`Supervisor`] and, per UAV,
//! the bridge's [`GuidanceState`], exchanging the swarm link's real messages on the episode's
//! clock. Each step every live UAV sends its `LAEI_UAV_STATE` (10 Hz, as the bridge) and its
//! acknowledgements; the supervisor's heartbeats, assignments and η reach the UAVs one step
//! later. A failed UAV says nothing more, so the supervisor finds it by silence, as it would.

use laei_bridge::guidance::GuidanceState;
use laei_bridge::wire;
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
                        // A new leader is not answered; the states that follow tell it.
                        let _association = g.on_heartbeat(now, sid, h);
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
                // As the bridge answers (laei_bridge::wire): the same rule, the same bytes.
                if let Some(ack) = wire::guidance_ack(own, msgid, term, epoch, &outcome) {
                    self.to_sup.push((own, ack));
                }
            }
            g.poll(now);
            let Some(b) = bodies.get(i) else { continue };
            let mut report = wire::StateReport::flying(now, own, b.pos, b.vel, g.assignment());
            report
                .flags
                .set(LaeiUavFlags::LAEI_UAV_FLAGS_FALLBACK, g.in_fallback());
            report.flags.set(
                LaeiUavFlags::LAEI_UAV_FLAGS_GOAL_REACHED,
                b.pos.distance(report.assignment.goal) < self.goal_radius,
            );
            report.guidance_age = g.age(now);
            self.to_sup.push((own, report.to_mavlink()));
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

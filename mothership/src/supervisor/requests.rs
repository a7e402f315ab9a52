//! Operator requests (the admin API): checked, then applied like the core's own decisions — a
//! journal snapshot first, then the guidance.

use super::{Goal, Output, RequestError, Supervisor, SupervisorEvent, eta_message};
use crate::eta::Eta;
use crate::status::check_names;
use laei_proto::dialect::*;
use laei_transforms::VmasPos;
use std::time::Duration;

impl Supervisor {
    fn require_active(&self) -> Result<(), RequestError> {
        if self.active {
            Ok(())
        } else {
            Err(RequestError::Standby(self.term))
        }
    }

    fn check_goal(&self, x: f64, y: f64) -> Result<(), RequestError> {
        if !x.is_finite() || !y.is_finite() {
            return Err(RequestError::NotFinite("goal"));
        }
        let [x0, y0, x1, y1] = self.cfg.bounds;
        if x < x0 || x > x1 || y < y0 || y > y1 {
            return Err(RequestError::OutOfGeofence {
                x,
                y,
                bounds: self.cfg.bounds,
            });
        }
        Ok(())
    }

    /// Assigns `id` the goal `(x, y)` (a new epoch).
    pub fn assign(
        &mut self,
        now: Duration,
        id: u8,
        x: f64,
        y: f64,
    ) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        if !self.uavs.contains_key(&id) {
            return Err(RequestError::NoSuchUav(id));
        }
        if self.failed.contains(&id) {
            return Err(RequestError::Failed(id));
        }
        self.check_goal(x, y)?;
        // Two UAVs cannot both settle nearer than α_safe: the mission would deadlock.
        let alpha = self.cfg.base_eta.alpha_safe;
        if let Some((other, g)) = self.goals.iter().find(|(u, g)| {
            **u != id && !self.failed.contains(u) && g.vmas().distance(VmasPos::new(x, y)) < alpha
        }) {
            return Err(RequestError::Invalid(format!(
                "goal ({x}, {y}) is within alpha_safe ({alpha}) of UAV {other}'s goal ({}, {}): \
                 two UAVs cannot both hold it",
                g.pos[0], g.pos[1]
            )));
        }
        let goal_id = self.goals.get(&id).map(|g| g.id).unwrap_or(0);
        self.goals.insert(
            id,
            Goal {
                id: goal_id,
                pos: [x, y],
            },
        );
        self.epoch = self.epoch.saturating_add(1);
        let mut out = vec![Output::Journal(self.snapshot())];
        self.send_guidance(now, id, &mut out);
        Ok(out)
    }

    /// Sets the fleet's goals (one per operational UAV, in id order) and assigns them
    /// travel-optimally.
    pub fn set_goals(
        &mut self,
        now: Duration,
        goals: &[[f64; 2]],
    ) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        for g in goals {
            self.check_goal(g[0], g[1])?;
        }
        let ops = self.operational();
        if goals.len() != ops.len() {
            return Err(RequestError::Invalid(format!(
                "{} goals for {} operational UAVs",
                goals.len(),
                ops.len()
            )));
        }
        let pos: Vec<VmasPos> = ops.iter().map(|(_, p)| *p).collect();
        let gp: Vec<VmasPos> = goals.iter().map(|g| VmasPos::new(g[0], g[1])).collect();
        let a = crate::optimal_assignment(&pos, &gp)
            .map_err(|e| RequestError::Invalid(e.to_string()))?;
        for (i, (u, _)) in ops.iter().enumerate() {
            let j = a[i];
            self.goals.insert(
                *u,
                Goal {
                    id: j as u8,
                    pos: goals[j],
                },
            );
        }
        self.epoch = self.epoch.saturating_add(1);
        let mut out = vec![Output::Journal(self.snapshot())];
        for (u, _) in ops {
            self.send_guidance(now, u, &mut out);
        }
        Ok(out)
    }

    /// Marks `id` failed by hand: recovery runs as for a detected failure.
    pub fn mark_failed(&mut self, now: Duration, id: u8) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        if !self.uavs.contains_key(&id) {
            return Err(RequestError::NoSuchUav(id));
        }
        let mut out = Vec::new();
        self.fail(
            now,
            id,
            "marked failed by the operator".into(),
            0.0,
            &mut out,
        );
        Ok(out)
    }

    /// Why `id`, failed, is not healthy enough to fly with the swarm again (`None`: it is): it
    /// must be heard within `state_timeout_s`, report no failsafe, a battery above the critical
    /// level, and be in the air under its bridge's control (or ready on the ground).
    pub fn unhealthy(&self, now: Duration, id: u8) -> Option<String> {
        let rec = self.uavs.get(&id)?;
        let Some(s) = rec.state.as_ref() else {
            return Some("never heard".into());
        };
        let age = rec.last_heard.map(|h| now.saturating_sub(h));
        if age.is_none_or(|a| a.as_secs_f64() > self.cfg.ms.state_timeout_s) {
            return Some(format!(
                "not heard for {:.1} s",
                age.map_or(f64::INFINITY, |a| a.as_secs_f64())
            ));
        }
        if s.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_FAILSAFE) {
            return Some("reports failsafe (PX4 has control)".into());
        }
        if s.battery_remaining >= 0
            && f64::from(s.battery_remaining) < self.cfg.ms.critical_battery_pct
        {
            return Some(format!("battery {} %", s.battery_remaining));
        }
        use LaeiPhase::*;
        match s.phase {
            LAEI_PHASE_CLIMBING | LAEI_PHASE_MISSION | LAEI_PHASE_READY => None,
            p => Some(format!(
                "in phase {}",
                format!("{p:?}")
                    .trim_start_matches("LAEI_PHASE_")
                    .to_ascii_lowercase()
            )),
        }
    }

    /// Failed UAVs that report healthy again: offered to the operator for reinstatement.
    pub fn reinstatable(&self, now: Duration) -> Vec<u8> {
        self.failed
            .iter()
            .copied()
            .filter(|id| self.unhealthy(now, *id).is_none())
            .collect()
    }

    /// Returns a failed UAV that reports healthy to the swarm, with a travel-optimal goal: when
    /// no other UAV is failed, the fleet file's goals are assigned again over every UAV (the
    /// mission as planned); otherwise the survivors' current goals plus the reinstated UAV's
    /// own fleet-file goal. Either way every UAV holds a goal of its own (two UAVs sent to one goal
    /// would deadlock the mission). A new epoch, journalled before it is sent.
    pub fn reinstate(&mut self, now: Duration, id: u8) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        if !self.uavs.contains_key(&id) {
            return Err(RequestError::NoSuchUav(id));
        }
        if !self.failed.contains(&id) {
            return Err(RequestError::Invalid(format!("UAV {id} is not failed")));
        }
        if let Some(why) = self.unhealthy(now, id) {
            return Err(RequestError::Invalid(format!(
                "UAV {id} is not healthy: {why}"
            )));
        }
        let own_goal = self
            .cfg
            .uavs
            .iter()
            .find(|(u, _)| *u == id)
            .map(|(_, g)| *g)
            .ok_or(RequestError::NoSuchUav(id))?;
        self.failed.remove(&id);
        let ops: Vec<(u8, VmasPos)> = self
            .uavs
            .values()
            .filter(|r| !self.failed.contains(&r.id))
            .filter_map(|r| Some((r.id, r.pos()?)))
            .collect();
        let goals: Vec<VmasPos> = if self.failed.is_empty() {
            ops.iter()
                .filter_map(|(u, _)| self.cfg.uavs.iter().find(|(v, _)| v == u).map(|(_, g)| *g))
                .collect()
        } else {
            ops.iter()
                .filter_map(|(u, _)| {
                    if *u == id {
                        Some(own_goal)
                    } else {
                        self.goals.get(u).map(Goal::vmas)
                    }
                })
                .collect()
        };
        if goals.len() != ops.len() {
            self.failed.insert(id);
            return Err(RequestError::Invalid(format!(
                "{} goals for {} operational UAVs (a UAV without a goal or a state)",
                goals.len(),
                ops.len()
            )));
        }
        let pos: Vec<VmasPos> = ops.iter().map(|(_, p)| *p).collect();
        let a = match crate::optimal_assignment(&pos, &goals) {
            Ok(a) => a,
            Err(e) => {
                self.failed.insert(id);
                return Err(RequestError::Invalid(e.to_string()));
            }
        };
        for (i, (u, p)) in ops.iter().enumerate() {
            let j = a[i];
            let g = goals[j];
            self.goals.insert(
                *u,
                Goal {
                    id: j as u8,
                    pos: [g.x, g.y],
                },
            );
            if let Some(r) = self.uavs.get_mut(u) {
                r.assigned_distance = p.distance(g);
            }
        }
        self.epoch = self.epoch.saturating_add(1);
        let mut out = vec![
            Output::Event(SupervisorEvent::Reinstated {
                id,
                goals: self.goals.clone(),
            }),
            Output::Journal(self.snapshot()),
        ];
        for (u, _) in ops {
            self.send_guidance(now, u, &mut out);
        }
        Ok(out)
    }

    /// Sets η for one UAV (or all with `None`); values outside the rule table's bounds are refused.
    pub fn set_eta(&mut self, id: Option<u8>, e: Eta) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        e.check_bounds().map_err(RequestError::Invalid)?;
        let targets: Vec<u8> = match id {
            Some(i) if !self.uavs.contains_key(&i) => return Err(RequestError::NoSuchUav(i)),
            Some(i) => vec![i],
            None => self.uavs.keys().copied().collect(),
        };
        for t in &targets {
            self.eta.insert(*t, e);
        }
        // A new version of the guidance: each UAV's answer to this η is told apart from its
        // answers to the η it had (the console waits for it).
        self.epoch = self.epoch.saturating_add(1);
        let mut out = vec![Output::Journal(self.snapshot())];
        for t in targets {
            out.push(Output::Send(eta_message(t, self.term, self.epoch, &e)));
        }
        Ok(out)
    }

    /// An operator command for one UAV or all.
    pub fn command(
        &mut self,
        target: Option<u8>,
        command: LaeiCommand,
    ) -> Result<Vec<Output>, RequestError> {
        self.require_active()?;
        if let Some(i) = target
            && !self.uavs.contains_key(&i)
        {
            return Err(RequestError::NoSuchUav(i));
        }
        if command == LaeiCommand::LAEI_COMMAND_LAUNCH {
            return Err(RequestError::Invalid(
                "a launch goes through launch(), which checks each UAV's go/no-go".into(),
            ));
        }
        let mut out = vec![Output::Journal(self.snapshot())];
        self.push_command(
            target.unwrap_or(0),
            command,
            LaeiCommandFlags::empty(),
            &mut out,
        );
        Ok(out)
    }

    /// Commands are not retried by acknowledgement: three copies of a new sequence number.
    fn push_command(
        &mut self,
        target: u8,
        command: LaeiCommand,
        flags: LaeiCommandFlags,
        out: &mut Vec<Output>,
    ) {
        self.command_seq = self.command_seq.saturating_add(1);
        let msg = MavMessage::LAEI_MISSION_COMMAND(LAEI_MISSION_COMMAND_DATA {
            term: self.term,
            seq: self.command_seq,
            target_uav: target,
            command,
            flags,
        });
        out.extend([
            Output::Send(msg.clone()),
            Output::Send(msg.clone()),
            Output::Send(msg),
        ]);
    }

    /// LAUNCH to `targets` (every UAV of the fleet when `None`): sent, UAV by UAV, only to those
    /// whose last state reports go (LAEI_UAV_FLAGS_GO), unless `force`; failed UAVs never. A
    /// forced launch still needs the checks the bridge does not let an operator override.
    pub fn launch(
        &mut self,
        targets: Option<&[u8]>,
        force: bool,
    ) -> Result<(LaunchPlan, Vec<Output>), RequestError> {
        self.require_active()?;
        let ids: Vec<u8> = match targets {
            Some(t) => {
                for id in t {
                    if !self.uavs.contains_key(id) {
                        return Err(RequestError::NoSuchUav(*id));
                    }
                }
                t.to_vec()
            }
            None => self.uavs.keys().copied().collect(),
        };
        let mut plan = LaunchPlan::default();
        for id in ids {
            let state = self.uavs.get(&id).and_then(|r| r.state.as_ref());
            let why_not = if self.failed.contains(&id) {
                Some("failed".to_string())
            } else {
                match state {
                    None => Some("not heard".to_string()),
                    Some(s) if s.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_GO) => None,
                    Some(_) if force => None,
                    Some(s) if s.phase != LaeiPhase::LAEI_PHASE_READY => {
                        Some(format!("not ready on the ground ({:?})", s.phase))
                    }
                    Some(s) => Some(format!("no-go: {}", check_names(s.checks_failed))),
                }
            };
            match why_not {
                Some(reason) => {
                    plan.held.insert(id, reason);
                }
                None => plan.sent.push(id),
            }
        }
        let mut out = Vec::new();
        if !plan.sent.is_empty() {
            out.push(Output::Journal(self.snapshot()));
            let flags = if force {
                LaeiCommandFlags::LAEI_COMMAND_FLAGS_FORCE
            } else {
                LaeiCommandFlags::empty()
            };
            for id in plan.sent.clone() {
                self.push_command(id, LaeiCommand::LAEI_COMMAND_LAUNCH, flags, &mut out);
            }
        }
        Ok((plan, out))
    }
}

/// What a launch request did: the UAVs it was sent to, and why each other one was held back.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LaunchPlan {
    pub sent: Vec<u8>,
    pub held: std::collections::BTreeMap<u8, String>,
}

//! Operator requests (the admin API): checked, then applied like the core's own decisions — a
//! journal snapshot first, then the guidance.

use super::{Goal, Output, RequestError, Supervisor, eta_message};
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

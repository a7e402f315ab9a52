//! The control step (the policy, or the navigator as fallback or stall escape; the terminal
//! approach; the safety filter), the mission's end, and the setpoint due each tick.

use super::{Bridge, Command, Event, Output, Phase, position_setpoint, secs, velocity_setpoint};
use crate::controller::{ControlParams, Neighbor};
use crate::escape::{self, Pilot};
use crate::navigator::NeighborInfo;
use crate::pipeline::{self, StepLimits};
use crate::safety;
use laei_transforms::{NedPos, NedVel, VmasVel};
use mavlink::dialects::common::SET_POSITION_TARGET_LOCAL_NED_DATA;
use std::time::Duration;

pub(super) const ALTITUDE_TOLERANCE_M: f64 = 0.3;
/// Neighbour states younger than this are extrapolated by their velocity.
const FRESH: Duration = Duration::from_millis(300);

impl Bridge {
    /// Why the mission is over for this UAV, if it is.
    pub(super) fn mission_over(&mut self, now: Duration) -> Option<&'static str> {
        if self
            .airborne_since
            .is_some_and(|t| now.saturating_sub(t) > secs(self.cfg.mission.timeout_s))
        {
            return Some("mission timeout");
        }
        self.at_goal_since?;
        let stale = secs(self.cfg.control.neighbor_timeout_s);
        let peers_done = self.cfg.peers.iter().all(|id| {
            self.neighbors
                .all(now)
                .find(|(s, _)| s.id == *id)
                .is_none_or(|(s, age)| age > stale || s.at_goal || !s.operational)
        });
        if !peers_done {
            self.all_done_since = None;
            return None;
        }
        let since = *self.all_done_since.get_or_insert(now);
        (now.saturating_sub(since) >= secs(self.cfg.mission.hold_s))
            .then_some("every UAV at its goal")
    }

    pub(super) fn control_step(&mut self, now: Duration, out: &mut Vec<Output>) {
        let Some((p_ned, v_ned)) = self.position_valid(now) else {
            return; // no fresh state: no output, so the setpoint stream stalls and PX4 fails safe
        };
        // An operator's HOLD and a UAV a supervisor marked failed hold a position in the air,
        // latched when the hold began: a position setpoint, which PX4 holds against drift.
        let airborne = matches!(
            self.phase,
            Phase::EnteringOffboard { .. } | Phase::Climbing { .. } | Phase::Mission
        ) && !self.on_ground();
        if airborne && (self.holding || self.guidance.marked_failed()) {
            let at = *self.hold_at.get_or_insert(p_ned);
            self.command = Some((now, Command::HoldAt(at)));
            return;
        }
        self.hold_at = None;
        #[cfg(test)]
        let controller = !self.knobs.no_controller;
        #[cfg(not(test))]
        let controller = true;
        let cmd_vmas = if controller
            && self.phase == Phase::Mission
            && !self.holding
            && !self.guidance.marked_failed()
        {
            self.mission_command(now, p_ned, v_ned, out)
        } else {
            VmasVel::ZERO
        };
        let mut v = self.cfg.transform.vel_to_ned(cmd_vmas);
        v.down = self.vertical_speed(p_ned);
        if v.is_finite() {
            self.command = Some((now, Command::Velocity(v)));
        } else {
            self.command = Some((now, Command::Velocity(NedVel::ZERO)));
        }
    }

    /// The horizontal command in the mission phase: controller, terminal approach, safety filter.
    fn mission_command(
        &mut self,
        now: Duration,
        p_ned: NedPos,
        v_ned: NedVel,
        out: &mut Vec<Output>,
    ) -> VmasVel {
        let t = self.cfg.transform;
        let pos = t.to_vmas(p_ned);
        let vel = t.vel_to_vmas(v_ned);
        let neighbors = self.neighbor_list(now);
        let g = self.guidance.eta();
        let goal = self.goal();
        self.counters.control_steps += 1;
        let params = ControlParams {
            v_max: g.v_max,
            alpha_safe: g.alpha_safe,
            alpha_avoid: g.alpha_avoid,
            uav_radius: self.cfg.mission.uav_radius,
            goal_radius: self.cfg.mission.goal_radius,
        };
        let t_vmas = now.as_secs_f64() / t.time_scale();
        // What the learned controller and the safety filter see of the others.
        let moving: Vec<Neighbor> = neighbors
            .iter()
            .map(|n| Neighbor {
                pos: n.pos,
                vel: n.vel,
            })
            .collect();
        let lim = self.step_limits();
        // The learned controller flies unless it has stalled (crate::escape): then the navigator,
        // which also flies a bridge without one.
        let escaping = self.learned.is_some() && {
            let (pilot, change) = self
                .escape
                .step(t_vmas, pos, goal, self.cfg.mission.goal_radius);
            if let Some(c) = change {
                out.push(Output::Event(Event::Escape(c)));
            }
            pilot == Pilot::Navigator
        };
        let learned = if escaping {
            None
        } else {
            self.learned.as_mut()
        };
        let (safe, iv) = match learned {
            Some(learned) => {
                self.counters.policy_steps += 1;
                match learned.command(pos, vel, goal, &moving, &self.cfg.obstacles, g.to_array()) {
                    Ok(v) => pipeline::learned_setpoint(
                        v,
                        pos,
                        vel,
                        goal,
                        &moving,
                        &self.cfg.obstacles,
                        &lim,
                    ),
                    Err(e) => {
                        // Never a setpoint from a bad output: hold this step.
                        self.counters.policy_failures += 1;
                        out.push(Output::Event(Event::PolicyFailed {
                            reason: e.to_string(),
                        }));
                        pipeline::filtered_setpoint(
                            VmasVel::ZERO,
                            pos,
                            vel,
                            &moving,
                            &self.cfg.obstacles,
                            &lim,
                        )
                    }
                }
            }
            None => {
                let seen = if escaping {
                    self.counters.escape_steps += 1;
                    escape::escape_neighbors(&neighbors, g.v_max)
                } else {
                    neighbors
                };
                let nav = self.navigator.command(
                    t_vmas,
                    pos,
                    vel,
                    goal,
                    &seen,
                    &self.cfg.obstacles,
                    &params,
                    self.cfg.mission.bounds,
                );
                pipeline::filtered_setpoint(nav, pos, vel, &moving, &self.cfg.obstacles, &lim)
            }
        };
        if iv != safety::Interventions::default() {
            self.counters.safety_interventions += 1;
        }
        let reached = pos.distance(goal) < self.cfg.mission.goal_radius;
        match (reached, self.at_goal_since) {
            (true, None) => {
                self.at_goal_since = Some(now);
                out.push(Output::Event(Event::GoalReached));
            }
            (false, Some(_)) if pos.distance(goal) > 2.0 * self.cfg.mission.goal_radius => {
                self.at_goal_since = None
            }
            _ => {}
        }
        safe
    }

    /// The limits of this step (the terminal approach's and the safety filter's), in VMAS units.
    fn step_limits(&self) -> StepLimits {
        let t = self.cfg.transform;
        StepLimits::new(
            &self.cfg.control,
            t.time_scale(),
            t.scale(),
            self.cfg.mission.bounds,
            self.cfg.mission.uav_radius,
            &self.guidance.eta(),
        )
    }

    fn vertical_speed(&self, p: NedPos) -> f64 {
        match self.phase {
            Phase::Climbing { .. } | Phase::Mission => {
                let err = p.altitude() - self.cfg.transform.altitude();
                (err * 1.0).clamp(-self.cfg.control.climb_mps, self.cfg.control.climb_mps)
            }
            _ => 0.0,
        }
    }

    fn neighbor_list(&self, now: Duration) -> Vec<NeighborInfo> {
        let stale = secs(self.cfg.control.neighbor_timeout_s);
        self.neighbors
            .all(now)
            // A fresh state (up to a control period or two old) is carried forward by its age; an
            // older one stays where it was last seen, and a silent peer is kept there as a static
            // obstacle: safer to avoid a ghost than to hit a wreck.
            .map(|(s, age)| {
                let holding = s.at_goal && s.vel().norm() < 0.2 * self.guidance.eta().v_max;
                if age > stale {
                    NeighborInfo {
                        pos: s.pos(),
                        vel: VmasVel::ZERO,
                        stationary: true,
                    }
                } else if age > FRESH {
                    NeighborInfo {
                        pos: s.pos(),
                        vel: s.vel(),
                        stationary: holding,
                    }
                } else {
                    let dt = age.as_secs_f64() / self.cfg.transform.time_scale();
                    NeighborInfo {
                        pos: s.pos().advanced(s.vel(), dt),
                        vel: s.vel(),
                        stationary: holding,
                    }
                }
            })
            .collect()
    }

    /// The setpoint due now, if the bridge is streaming and its loop is healthy.
    pub(super) fn setpoint(&self, now: Duration) -> Option<SET_POSITION_TARGET_LOCAL_NED_DATA> {
        if !self.phase.streaming() {
            return None;
        }
        let (at, cmd) = self.command?;
        if now.saturating_sub(at) > secs(self.cfg.control.stall_s) {
            return None; // the loop stalled: stop commanding so PX4's offboard-loss failsafe acts
        }
        Some(match cmd {
            Command::Velocity(v) => velocity_setpoint(now, self.cfg.px4_sysid, v),
            Command::HoldAt(p) => position_setpoint(now, self.cfg.px4_sysid, p),
        })
    }
}

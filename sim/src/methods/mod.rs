//! The six methods of the paper's Table 2, each behind [`Method`]: it sees the whole world each
//! step (positions, velocities, who is alive, the obstacles) and commands one velocity setpoint
//! per UAV. Every method gets the scenario's `[guidance]` η (the same `v_max` and `α_safe`) and
//! the same actuator ([`crate::episode::force_for`]); nothing is tuned per method.
//!
//! | name | what | source |
//! | --- | --- | --- |
//! | `A*` | [`astar::AStar`]: grid A* per UAV on the obstacle map inflated by `r + α_safe`, followed at ≤ `v_max` | Hart, Nilsson & Raphael 1968 |
//! | `IG-A*` | [`astar::AStar::information_gain`]: A* whose step cost is `len·(1 + λ·(1 − IG))`, IG the unseen share of the sensing disc | see [`astar`] |
//! | `ORCA` | [`orca::Orca`]: reciprocal velocity obstacles toward the goal (`dodgy_2d`'s `compute_avoiding_velocity`) | van den Berg et al. 2011 |
//! | `GWO` | [`gwo::Gwo`]: grey-wolf optimisation of each UAV's waypoints, followed at ≤ `v_max` | Mirjalili, Mirjalili & Lewis 2014 |
//! | `PPO` | [`learned::Learned`] with `models/ppo`: the MAPPO policy trained with fixed η, no supervisor, no safety filter | Yu et al. 2022 (MAPPO) |
//! | `LAEI` | [`learned::Learned`] with `models/laei`: the η-conditioned policy, the bridge's safety filter, the supervisor core in the loop (reassignment, η rules, recovery) | the paper |

pub mod astar;
pub mod follow;
pub mod gwo;
pub mod learned;
pub mod orca;
pub mod remote;
mod supervised;

use crate::SimError;
use crate::scenario::Scenario;
use laei_mothership::supervisor::SupervisorEvent;
use laei_policy::observation::{Body, Disc};
use laei_transforms::{VmasPos, VmasVel};

/// What a method sees at one step.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub step: u32,
    /// Seconds since the start (VMAS time).
    pub t: f64,
    pub bodies: &'a [Body],
    pub alive: &'a [bool],
    pub obstacles: &'a [Disc],
}

/// A planner/controller flying every UAV of a scenario.
pub trait Method: std::fmt::Debug {
    /// The name in tables and figures.
    fn name(&self) -> &str;
    /// Prepares for `scn` (plans, resets state); called before step 0.
    fn reset(&mut self, scn: &Scenario) -> Result<(), SimError>;
    /// Velocity setpoints (units/s), one per UAV in fleet order; failed UAVs are ignored.
    fn command(&mut self, view: &View<'_>, out: &mut [VmasVel]) -> Result<(), SimError>;
    /// The goal each UAV is flying to now (fleet order).
    fn goals(&self) -> Vec<VmasPos>;
    /// Anything worth reporting about the last episode (recoveries, planner failures).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
    /// The remote policy's round trips of the last episode, if it flew with one.
    fn remote_stats(&self) -> Option<remote::RemoteStats> {
        None
    }
    /// The supervisor's events of the last episode with their times (s), if one flew along.
    fn supervisor_events(&self) -> Vec<(f64, SupervisorEvent)> {
        Vec::new()
    }
}

/// The names of the six methods, in the paper's column order.
pub const NAMES: [&str; 6] = ["GWO", "A*", "IG-A*", "ORCA", "PPO", "LAEI"];

/// The velocity toward `target` at up to `v_max`, slowing inside the last `v_max·dt·2` so the
/// UAV stops on it rather than overshooting.
pub fn seek(pos: VmasPos, target: VmasPos, v_max: f64, dt: f64) -> VmasVel {
    let d = pos.to(target);
    let dist = d.norm();
    if dist < 1e-9 {
        return VmasVel::ZERO;
    }
    let speed = v_max.min(dist / (2.0 * dt));
    d * (speed / dist)
}

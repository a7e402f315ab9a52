//! The training scenario's physics, ported from VMAS 1.5.2 (`vmas/simulator/core.py`):
//! holonomic discs, drag once per step, `substeps` semi-implicit Euler substeps, and VMAS's soft
//! contact force between overlapping discs, recomputed every substep.
//!
//! ```text
//! vel ← vel·(1 − drag)                                     once per step, before substep 0
//! for each substep (sub_dt = dt / substeps):
//!     f = clamp(u, ±u_range)·u_multiplier + Σ contact forces
//!     vel ← vel + f/m·sub_dt
//!     pos ← pos + vel·sub_dt
//! contact(a, b) = collision_force · k·ln(1 + e^{(r_a + r_b − d)/k}) · (p_a − p_b)/d,
//!     k = contact_margin, zero when d > r_a + r_b or d < 1e-6
//! ```
//! Obstacles do not move; a contact between two agents pushes both.

use crate::metadata::Physics;
use crate::observation::{Body, Disc};
use laei_transforms::{VmasPos, VmasVel};

/// `ln(1 + e^x)` without overflow (torch's `logaddexp(0, x)`).
fn softplus(x: f64) -> f64 {
    if x > 0.0 {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

/// The force on the disc at `a` from overlapping the disc at `b`.
pub fn contact_force(physics: &Physics, a: VmasPos, b: VmasPos, dist_min: f64) -> VmasVel {
    let delta = b.to(a); // p_a − p_b
    let d = delta.norm();
    if d > dist_min || d < 1e-6 {
        return VmasVel::ZERO;
    }
    let k = physics.contact_margin;
    let penetration = softplus((dist_min - d) / k) * k;
    delta * (physics.collision_force * penetration / d)
}

/// The force VMAS applies for an action: clamped to `±u_range`, times `u_multiplier`.
fn applied_force(p: &Physics, u: [f64; 2]) -> VmasVel {
    let clamp = |x: f64| x.clamp(-p.u_range, p.u_range) * p.u_multiplier;
    VmasVel::new(clamp(u[0]), clamp(u[1]))
}

/// A world of moving agents and static obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub physics: Physics,
    pub agents: Vec<Body>,
    pub obstacles: Vec<Disc>,
    forces: Vec<VmasVel>,
}

impl World {
    pub fn new(physics: Physics, agents: Vec<Body>, obstacles: Vec<Disc>) -> Self {
        let forces = vec![VmasVel::ZERO; agents.len()];
        Self {
            physics,
            agents,
            obstacles,
            forces,
        }
    }

    /// One VMAS step with `actions[i]` the force asked of agent `i` (clamped to `u_range`).
    /// Missing actions are zero.
    pub fn step(&mut self, actions: &[[f64; 2]]) {
        let p = self.physics;
        let sub_dt = p.dt / f64::from(p.substeps);
        let r = p.agent_radius;
        for a in &mut self.agents {
            a.vel = a.vel * (1.0 - p.drag);
        }
        for _ in 0..p.substeps {
            for (i, f) in self.forces.iter_mut().enumerate() {
                *f = applied_force(&p, actions.get(i).copied().unwrap_or([0.0, 0.0]));
            }
            let n = self.agents.len();
            for i in 0..n {
                for j in i + 1..n {
                    let f = contact_force(&p, self.agents[i].pos, self.agents[j].pos, 2.0 * r);
                    self.forces[i] = self.forces[i] + f;
                    self.forces[j] = self.forces[j] - f;
                }
                for o in &self.obstacles {
                    let f = contact_force(&p, self.agents[i].pos, o.center, r + o.radius);
                    self.forces[i] = self.forces[i] + f;
                }
            }
            for (a, f) in self.agents.iter_mut().zip(&self.forces) {
                a.vel = a.vel + *f * (sub_dt / p.mass);
                a.pos = a.pos.advanced(a.vel, sub_dt);
            }
        }
    }
}

/// The velocity a force leads to after one step from `vel`, contacts aside:
/// `v·(1 − drag) + u·dt/m`. This is the setpoint the bridge sends for a policy action.
pub fn velocity_after_step(physics: &Physics, vel: VmasVel, force: [f64; 2]) -> VmasVel {
    vel * (1.0 - physics.drag) + applied_force(physics, force) * (physics.dt / physics.mass)
}

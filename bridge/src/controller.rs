//! The deterministic local controller: goal seeking, the paper's Collision Avoidance Vector
//! against neighbours, repulsion from obstacles and close neighbours, and speed ≤ `v_max`.
//!
//! It is the bridge's controller until a learned policy is loaded, and its fallback autonomy
//! afterwards. Everything is in VMAS units; the bridge converts through `laei-transforms`.
//!
//! ```text
//! v = v_max·û_wp·min(1, d_goal/d_slow)                   goal seeking via the path's waypoint
//!   + α_avoid·(k_cav·R_i + Σ repulsion + Σ detour)        avoidance
//! R_ij = max(0, −(v_j − v_i)·(p_j − p_i)) / (|p_j − p_i|³ + ε) · (p_i − p_j)/|p_i − p_j|
//! ```
//! Repulsion grows as `1/c − 1/c₀` when the clearance `c` to a neighbour or an obstacle surface
//! falls below the influence distance `c₀ = 2·α_safe`. The detour term turns the UAV around an
//! obstacle in its way toward whichever side its goal lies on, and to the right of a neighbour in
//! its way (everyone keeping right resolves head-on meetings). The result is clamped to `v_max`.

use laei_transforms::{VmasPos, VmasVel};

/// What the controller knows of another UAV: the policy's observation type, so both controllers
/// read the same neighbour list.
pub type Neighbor = laei_policy::observation::Body;

/// A static circular obstacle (the policy's type too).
pub type CircleObstacle = laei_policy::observation::Disc;

/// The parts of η the controller uses, and the geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlParams {
    pub v_max: f64,
    pub alpha_safe: f64,
    pub alpha_avoid: f64,
    pub uav_radius: f64,
    pub goal_radius: f64,
}

/// Gains; the defaults are what the canonical mission and the random-scenario test fly with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Distance over which the UAV slows down toward its goal.
    pub slow_radius: f64,
    pub k_cav: f64,
    pub k_repulse: f64,
    pub k_detour: f64,
    /// Neighbours farther than this are not considered.
    pub sensing_range: f64,
    pub cav_epsilon: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            slow_radius: 0.25,
            k_cav: 0.02,
            k_repulse: 0.02,
            k_detour: 0.8,
            sensing_range: 1.0,
            cav_epsilon: 1e-3,
        }
    }
}

/// The Collision Avoidance Vector `R_i = Σ_j R_ij` of the paper.
pub fn collision_avoidance_vector(
    pos: VmasPos,
    vel: VmasVel,
    neighbors: &[Neighbor],
    epsilon: f64,
) -> VmasVel {
    let me = Neighbor { pos, vel };
    neighbors.iter().fold(VmasVel::ZERO, |acc, n| {
        acc + laei_policy::observation::cav_term(me, *n, epsilon)
    })
}

/// The controller's velocity command for a UAV at `pos` moving at `vel`.
#[allow(clippy::too_many_arguments)]
pub fn local_controller(
    pos: VmasPos,
    vel: VmasVel,
    goal: VmasPos,
    waypoint: VmasPos,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    p: &ControlParams,
    g: &Gains,
) -> VmasVel {
    let d_goal = pos.distance(goal);
    let to_wp = pos.to(waypoint);
    let d_wp = to_wp.norm();
    let dir = if d_wp > 1e-9 {
        to_wp * (1.0 / d_wp)
    } else {
        VmasVel::ZERO
    };
    let seek = dir * (p.v_max * (d_goal / g.slow_radius).min(1.0));
    // Following a planned detour: the plan already goes around obstacles.
    let detour_obstacles = waypoint == goal;
    let near: Vec<Neighbor> = neighbors
        .iter()
        .copied()
        .filter(|n| n.pos.distance(pos) < g.sensing_range)
        .collect();
    let mut avoid = collision_avoidance_vector(pos, vel, &near, g.cav_epsilon) * g.k_cav;
    let influence = 2.0 * p.alpha_safe;
    let right = VmasVel::new(dir.y, -dir.x);
    let mut push = |center: VmasPos, clearance: f64, detour_side: Option<VmasVel>| {
        if clearance >= influence {
            return;
        }
        let away = center.to(pos);
        let n = away.norm();
        if n <= 1e-9 {
            return;
        }
        let away = away * (1.0 / n);
        let c = clearance.max(0.01);
        avoid = avoid + away * (g.k_repulse * (1.0 / c - 1.0 / influence));
        // In the way: ahead of us and the goal is beyond it.
        let ahead = (-away.dot(dir)).max(0.0);
        let Some(detour_side) = detour_side else {
            return;
        };
        if ahead > 0.0 && center.distance(pos) < d_wp + p.alpha_safe {
            let closeness = 1.0 - clearance.max(0.0) / influence;
            avoid = avoid + detour_side * (g.k_detour * p.v_max * ahead * closeness);
        }
    };
    for o in obstacles {
        let clearance = o.center.distance(pos) - o.radius - p.uav_radius;
        // Go around on the side the goal already lies on.
        let side = if pos.to(o.center).x * dir.y - pos.to(o.center).y * dir.x >= 0.0 {
            VmasVel::new(-right.x, -right.y)
        } else {
            right
        };
        push(o.center, clearance, detour_obstacles.then_some(side));
    }
    for n in &near {
        let clearance = n.pos.distance(pos) - 2.0 * p.uav_radius;
        push(n.pos, clearance, Some(right));
    }
    (seek + avoid * p.alpha_avoid).clamp_norm(p.v_max)
}

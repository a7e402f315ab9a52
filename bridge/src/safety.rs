//! The safety filter between any controller (learned or fallback) and the setpoint stream.
//!
//! In order: a non-finite command becomes a hold (zero velocity); speed is clamped to `v_max`;
//! near the geofence the outward part of the velocity is removed; toward a neighbour (centre to
//! centre) or an obstacle surface at clearance `c`, the closing speed is limited to what the
//! vehicle can still stop from before reaching `α_safe` — reacting after `t_r`, then braking at
//! `a`: the `v` with `v·t_r + v²/(2a) = c − α_safe` — less the
//! speed at which the other one is coming (each UAV takes the whole closing speed on itself), so
//! within `α_safe` nothing closes at all. The filter never adds speed, so `|out| ≤ min(|in|, v_max)`
//! always holds.
//!
//! [`filter_tracking`] also knows the vehicle's measured velocity. An autopilot's velocity loop
//! follows a new setpoint to first order, so a vehicle closing at `u` (its own measured closing
//! speed plus the other's approach) still covers about `u·lag` before a lower command takes hold.
//! That distance comes off the margin first. Without it, the vehicle decelerates only as fast as
//! each step's slightly lower limit asks and runs past the envelope: in the simulator the learned
//! policy's closest pairs came to 1.16–1.34 m at 20 UAVs with α_safe = 1.5 m (docs/scale.md).

use crate::controller::{CircleObstacle, Neighbor};
use laei_transforms::{VmasPos, VmasVel};

/// What the filter enforces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    pub v_max: f64,
    pub alpha_safe: f64,
    /// `[x_min, y_min, x_max, y_max]`.
    pub bounds: [f64; 4],
    pub uav_radius: f64,
    /// Deceleration the vehicle can be counted on for (VMAS units/s²).
    pub brake_accel: f64,
    /// How long a new command takes to start braking the vehicle (VMAS seconds): a control
    /// period plus the autopilot's velocity-loop lag. The vehicle covers `v·reaction` first.
    pub reaction: f64,
    /// Time constant of the autopilot's velocity loop (VMAS seconds; PX4: 1 / MPC_XY_VEL_P_ACC).
    /// Used by [`filter_tracking`] only.
    pub lag: f64,
}

/// The fastest closing speed from which the vehicle still stops within `margin`, reacting after
/// `reaction` and then braking at `accel`: the `v` with `v·reaction + v²/(2·accel) = margin`.
pub fn brakeable_speed(margin: f64, accel: f64, reaction: f64) -> f64 {
    if margin <= 0.0 {
        return 0.0;
    }
    let at = accel * reaction.max(0.0);
    -at + (at * at + 2.0 * accel * margin).sqrt()
}

/// Why the filter changed a command (several can apply).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Interventions {
    pub non_finite: bool,
    pub speed: bool,
    pub geofence: bool,
    pub separation: bool,
}

/// Limits the component of `v` along `-n` (toward what the unit vector `n` points away from) to
/// `max_closing`.
fn limit_closing(v: VmasVel, n: VmasVel, max_closing: f64) -> (VmasVel, bool) {
    let closing = -v.dot(n);
    if closing > max_closing {
        (v + n * (closing - max_closing), true)
    } else {
        (v, false)
    }
}

fn remove_closing(v: VmasVel, n: VmasVel) -> (VmasVel, bool) {
    limit_closing(v, n, 0.0)
}

pub fn filter(
    pos: VmasPos,
    cmd: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &SafetyLimits,
) -> (VmasVel, Interventions) {
    filter_inner(pos, None, cmd, neighbors, obstacles, lim)
}

/// [`filter`] for a vehicle measured at velocity `vel`: the distance it closes within one
/// velocity-loop time constant (`lim.lag`) is taken off each margin first (see the module
/// documentation). A non-finite `vel` counts as unknown: plain [`filter`].
pub fn filter_tracking(
    pos: VmasPos,
    vel: VmasVel,
    cmd: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &SafetyLimits,
) -> (VmasVel, Interventions) {
    filter_inner(pos, Some(vel), cmd, neighbors, obstacles, lim)
}

fn filter_inner(
    pos: VmasPos,
    vel: Option<VmasVel>,
    cmd: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &SafetyLimits,
) -> (VmasVel, Interventions) {
    let vel = vel.filter(|v| v.is_finite());
    let lag = if lim.lag.is_finite() {
        lim.lag.max(0.0)
    } else {
        0.0
    };
    let mut iv = Interventions::default();
    if !cmd.is_finite() || !pos.is_finite() {
        iv.non_finite = true;
        return (VmasVel::ZERO, iv);
    }
    let mut v = cmd;
    if v.norm() > lim.v_max {
        iv.speed = true;
        v = v.clamp_norm(lim.v_max);
    }
    let [x0, y0, x1, y1] = lim.bounds;
    let m = lim.uav_radius;
    for (outside, n) in [
        (pos.x <= x0 + m, VmasVel::new(1.0, 0.0)),
        (pos.x >= x1 - m, VmasVel::new(-1.0, 0.0)),
        (pos.y <= y0 + m, VmasVel::new(0.0, 1.0)),
        (pos.y >= y1 - m, VmasVel::new(0.0, -1.0)),
    ] {
        if outside {
            let (nv, changed) = remove_closing(v, n);
            v = nv;
            iv.geofence |= changed;
        }
    }
    // `approach` is how fast the other one is coming at us along the line between us: both UAVs
    // apply the same rule, and each takes the whole closing speed on itself.
    let mut guard = |center: VmasPos, clearance: f64, other_vel: VmasVel| {
        let away = center.to(pos);
        let d = away.norm();
        if d <= 1e-12 {
            return;
        }
        let n = away * (1.0 / d);
        let approach = other_vel.dot(n).max(0.0);
        // Covered before a new command takes hold: both closings, for one time constant.
        let ahead = vel.map_or(0.0, |u| ((-u.dot(n)).max(0.0) + approach) * lag);
        let margin = clearance - lim.alpha_safe - ahead;
        let max_closing = brakeable_speed(margin, lim.brake_accel, lim.reaction);
        let allowed = (max_closing - approach).max(0.0);
        if allowed >= lim.v_max {
            return;
        }
        let (nv, changed) = limit_closing(v, n, allowed);
        v = nv;
        iv.separation |= changed;
    };
    for n in neighbors {
        guard(n.pos, n.pos.distance(pos), n.vel);
    }
    for o in obstacles {
        guard(o.center, o.center.distance(pos) - o.radius, VmasVel::ZERO);
    }
    // Removing components one constraint at a time can leave a closing part on an earlier one
    // when two constraints meet at an angle: stop rather than push into either.
    let still_closing = neighbors
        .iter()
        .map(|n| (n.pos, n.pos.distance(pos)))
        .chain(
            obstacles
                .iter()
                .map(|o| (o.center, o.center.distance(pos) - o.radius)),
        )
        .any(|(c, clearance)| clearance < lim.alpha_safe && c.to(pos).dot(v) < -1e-12);
    if still_closing {
        v = VmasVel::ZERO;
        iv.separation = true;
    }
    (v, iv)
}

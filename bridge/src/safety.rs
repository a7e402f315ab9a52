//! The safety filter between any controller (learned or fallback) and the setpoint stream.
//!
//! In order: a non-finite command becomes a hold (zero velocity); speed is clamped to `v_max`;
//! near the geofence the outward part of the velocity is removed; within `α_safe` of a neighbour
//! (centre to centre) or an obstacle surface, the part of the velocity that closes the distance
//! is removed. The filter never adds speed, so `|out| ≤ min(|in|, v_max)` always holds.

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
}

/// Why the filter changed a command (several can apply).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Interventions {
    pub non_finite: bool,
    pub speed: bool,
    pub geofence: bool,
    pub separation: bool,
}

/// Removes the component of `v` along `-n` (toward what `n` points away from), if closing.
fn remove_closing(v: VmasVel, n: VmasVel) -> (VmasVel, bool) {
    let along = v.dot(n);
    if along < 0.0 { (v - n * along, true) } else { (v, false) }
}

pub fn filter(
    pos: VmasPos,
    cmd: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &SafetyLimits,
) -> (VmasVel, Interventions) {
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
    let mut guard = |center: VmasPos, clearance: f64| {
        if clearance >= lim.alpha_safe {
            return;
        }
        let away = center.to(pos);
        let d = away.norm();
        if d <= 1e-12 {
            return;
        }
        let (nv, changed) = remove_closing(v, away * (1.0 / d));
        v = nv;
        iv.separation |= changed;
    };
    for n in neighbors {
        guard(n.pos, n.pos.distance(pos));
    }
    for o in obstacles {
        guard(o.center, o.center.distance(pos) - o.radius);
    }
    // Removing components one constraint at a time can leave a closing part on an earlier one
    // when two constraints meet at an angle: stop rather than push into either.
    let still_closing = neighbors.iter().map(|n| (n.pos, n.pos.distance(pos))).chain(obstacles.iter().map(|o| (o.center, o.center.distance(pos) - o.radius)))
        .any(|(c, clearance)| clearance < lim.alpha_safe && c.to(pos).dot(v) < -1e-12);
    if still_closing {
        v = VmasVel::ZERO;
        iv.separation = true;
    }
    (v, iv)
}

//! Terminal approach: the last stretch to the goal flown directly, not by the policy.
//!
//! A learned policy can settle short of its goal when another UAV is parked at a goal nearby:
//! the goal's pull and the neighbour's push balance (`docs/evaluation.md`: 7 of 100 random
//! scenarios). Within [`RANGE`] of the goal, when the straight segment to it keeps `α_safe` from
//! every neighbour's centre and every obstacle's surface, the UAV flies that segment at
//! `≤ v_max`, slowing onto the goal. The safety filter still comes after it.
//!
//! The speed profile ([`Approach::speed`]) is made for an autopilot whose velocity loop lags its
//! setpoints to first order (time constant `lag`; PX4: 1 / MPC_XY_VEL_P_ACC, 0.55 s at its
//! default). At distance `d`, closing at the measured `u`, it commands the `v` with
//! `v·R + v²/(2a) = d − u·lag` ([`brakeable_speed`]), `R = 2·period + 4·lag`: the distance the
//! vehicle covers before a lower command takes hold is kept in reserve, as the safety filter
//! does, and near the goal (`v ≈ (d − u·lag)/R`) the loop `lag·d̈ + (1 + lag/R)·ḋ + d/R = 0` is
//! overdamped, and stays so for a real lag up to about 1.6 times the configured one (`R = 4·lag`
//! alone would be critically damped with no reserve at all). With the fleet file's values
//! (10 Hz, lag 0.4 s, 1.5 m/s², 10 m per unit) it asks 1.3 m/s at 3 m from the goal, 0.5 m/s at
//! 1 m. With no lag it is the former profile, `d/(2·period)` ([`approach`]), made for the
//! training simulator's vehicles, which follow a command within one step. That profile
//! commanded full speed until `2·v_max·period` (0.6 m) from the goal: flown by a vehicle lagging
//! 0.55 s (PX4's default, more than the fleet file's 0.4 s), it ran up to 1.27 m past the goal,
//! reversed at up to 2.1 m/s and left `goal_radius` again after reaching it; this one neither
//! overshoots nor reverses and settles within 3.9 s of taking over, over 555 approaches from
//! eight bearings at up to `v_max` (`bridge/tests/terminal_approach.rs`).

use crate::controller::{CircleObstacle, Neighbor};
use crate::safety::brakeable_speed;
use laei_transforms::{VmasPos, VmasVel};

/// Distance to the goal (VMAS units) within which the terminal approach may take over.
pub const RANGE: f64 = 0.3;

/// The limits of the approach and how the vehicle follows a velocity setpoint, in VMAS units and
/// VMAS seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Clearance the straight segment must keep from neighbours' centres and obstacles' surfaces.
    pub alpha_safe: f64,
    pub v_max: f64,
    /// The control period: each command is flown this long.
    pub period: f64,
    /// Time constant of the autopilot's velocity loop (`[control] velocity_lag_s`).
    pub lag: f64,
    /// Deceleration the vehicle can be counted on for (`[control] brake_mps2`); infinite for the
    /// linear profile alone.
    pub brake_accel: f64,
}

impl Approach {
    /// The speed toward the goal at distance `d`, for a vehicle measured closing on it at
    /// `closing` (see the module documentation). Non-finite inputs give a non-finite speed.
    pub fn speed(&self, d: f64, closing: f64) -> f64 {
        let lag = self.lag.max(0.0);
        let reaction = 2.0 * self.period.max(1e-3) + 4.0 * lag;
        let margin = d - closing.max(0.0) * lag;
        let v = if self.brake_accel == f64::INFINITY {
            margin.max(0.0) / reaction
        } else {
            brakeable_speed(margin, self.brake_accel.max(0.0), reaction)
        };
        // `min` would hide a NaN behind `v_max`.
        if v.is_nan() { v } else { self.v_max.min(v) }
    }
}

/// Distance from `p` to the segment `a → b`.
fn to_segment(p: VmasPos, a: VmasPos, b: VmasPos) -> f64 {
    let ab = a.to(b);
    let len2 = ab.dot(ab);
    let t = if len2 > 1e-18 {
        (a.to(p).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance(a.advanced(ab, t))
}

/// The direct velocity to `goal` under the former profile, `min(v_max, d/(2·period))`, for a
/// vehicle that follows each command within a step (the training simulator's); `None` when it is
/// too far or the way is not clear. [`approach_tracking`] is the one for an autopilot.
pub fn approach(
    pos: VmasPos,
    goal: VmasPos,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    alpha_safe: f64,
    v_max: f64,
    period: f64,
) -> Option<VmasVel> {
    let ideal = Approach {
        alpha_safe,
        v_max,
        period,
        lag: 0.0,
        brake_accel: f64::INFINITY,
    };
    approach_tracking(pos, VmasVel::ZERO, goal, neighbors, obstacles, &ideal)
}

/// The direct velocity to `goal` for a vehicle at `pos` measured at `vel`, with the speed of
/// [`Approach::speed`]; `None` when it is too far or the way is not clear. A non-finite `vel`
/// counts as unknown (not closing).
pub fn approach_tracking(
    pos: VmasPos,
    vel: VmasVel,
    goal: VmasPos,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    a: &Approach,
) -> Option<VmasVel> {
    let d = pos.distance(goal);
    let usable = d.is_finite() && d <= RANGE && a.v_max.is_finite() && a.v_max > 0.0;
    if !usable {
        return None;
    }
    let clear = neighbors
        .iter()
        .all(|n| to_segment(n.pos, pos, goal) >= a.alpha_safe)
        && obstacles
            .iter()
            .all(|o| to_segment(o.center, pos, goal) - o.radius >= a.alpha_safe);
    if !clear {
        return None;
    }
    if d < 1e-9 {
        return Some(VmasVel::ZERO);
    }
    let toward = pos.to(goal) * (1.0 / d);
    let closing = if vel.is_finite() {
        vel.dot(toward)
    } else {
        0.0
    };
    let speed = a.speed(d, closing);
    speed.is_finite().then(|| toward * speed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(x: f64, y: f64) -> Neighbor {
        Neighbor {
            pos: VmasPos::new(x, y),
            vel: VmasVel::ZERO,
        }
    }

    #[test]
    fn flies_straight_when_clear_and_not_when_blocked_or_far() {
        let (p, g) = (VmasPos::new(0.0, 0.0), VmasPos::new(0.2, 0.0));
        let v = approach(p, g, &[n(0.2, 0.3)], &[], 0.15, 0.3, 0.1).expect("clear");
        assert!((v.x - 0.3).abs() < 1e-12 && v.y.abs() < 1e-12);
        // A neighbour 0.1 from the segment blocks it; so does an obstacle surface.
        assert!(approach(p, g, &[n(0.1, 0.1)], &[], 0.15, 0.3, 0.1).is_none());
        let o = CircleObstacle {
            center: VmasPos::new(0.1, 0.2),
            radius: 0.1,
        };
        assert!(approach(p, g, &[], &[o], 0.15, 0.3, 0.1).is_none());
        assert!(approach(p, VmasPos::new(0.5, 0.0), &[], &[], 0.15, 0.3, 0.1).is_none());
        // Slows onto the goal.
        let v = approach(p, VmasPos::new(0.01, 0.0), &[], &[], 0.15, 0.3, 0.1).expect("near");
        assert!((v.x - 0.05).abs() < 1e-12);
        assert!(approach(p, VmasPos::new(f64::NAN, 0.0), &[], &[], 0.15, 0.3, 0.1).is_none());
    }

    const PX4ISH: Approach = Approach {
        alpha_safe: 0.15,
        v_max: 0.3,
        period: 0.1,
        lag: 0.4,
        brake_accel: 0.15,
    };

    #[test]
    fn the_speed_is_what_can_still_stop_after_the_lag() {
        let a = PX4ISH;
        let r = 2.0 * a.period + 4.0 * a.lag;
        for (d, u) in [(0.29, 0.0), (0.29, 0.3), (0.1, 0.05), (0.01, 0.0)] {
            let v = a.speed(d, u);
            let margin = d - u * a.lag;
            assert!(
                (v * r + v * v / (2.0 * a.brake_accel) - margin).abs() < 1e-12,
                "{d} {u}"
            );
            assert!(v <= a.v_max);
        }
        // Closing faster than the distance allows: nothing commanded toward the goal.
        assert_eq!(a.speed(0.02, 0.3), 0.0);
        // Moving away is no reserve.
        assert_eq!(a.speed(0.1, -0.2), a.speed(0.1, 0.0));
        // It slows down well before the former profile did (full speed until 0.06).
        assert!(a.speed(0.06, 0.0) < 0.25 * a.v_max);
        assert!(a.speed(f64::NAN, 0.0).is_nan());
    }

    #[test]
    fn with_no_lag_and_no_braking_limit_it_is_the_former_profile() {
        let ideal = Approach {
            lag: 0.0,
            brake_accel: f64::INFINITY,
            ..PX4ISH
        };
        for d in [0.0, 0.01, 0.03, 0.06, 0.2] {
            assert_eq!(ideal.speed(d, 0.3), 0.3f64.min(d / 0.2));
        }
        let (p, g) = (VmasPos::new(0.0, 0.0), VmasPos::new(0.1, 0.0));
        let v = approach_tracking(p, VmasVel::new(0.1, 0.0), g, &[], &[], &PX4ISH).expect("near");
        assert!(v.x > 0.0 && v.x < 0.3 && v.y == 0.0, "{v:?}");
        // Closing too fast for the distance left: it commands nothing toward the goal.
        let v = approach_tracking(p, VmasVel::new(0.3, 0.0), g, &[], &[], &PX4ISH).expect("near");
        assert_eq!(v, VmasVel::ZERO);
        // An unknown velocity is no reserve.
        let unknown = approach_tracking(p, VmasVel::new(f64::NAN, 0.0), g, &[], &[], &PX4ISH);
        assert_eq!(
            unknown,
            approach_tracking(p, VmasVel::ZERO, g, &[], &[], &PX4ISH)
        );
    }
}

//! Terminal approach: the last stretch to the goal flown directly, not by the policy.
//!
//! A learned policy can settle short of its goal when another UAV is parked at a goal nearby:
//! the goal's pull and the neighbour's push balance (`docs/evaluation.md`: 7 of 100 random
//! scenarios). Within [`RANGE`] of the goal, when the straight segment to it keeps `α_safe` from
//! every neighbour's centre and every obstacle's surface, the UAV flies that segment at
//! `≤ v_max`, slowing onto the goal. The safety filter still comes after it.

use crate::controller::{CircleObstacle, Neighbor};
use laei_transforms::{VmasPos, VmasVel};

/// Distance to the goal (VMAS units) within which the terminal approach may take over.
pub const RANGE: f64 = 0.3;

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

/// The direct velocity to `goal`, or `None` when it is too far or the way is not clear.
/// `period` is the control period (s): the speed falls to `dist/(2·period)` near the goal.
pub fn approach(
    pos: VmasPos,
    goal: VmasPos,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    alpha_safe: f64,
    v_max: f64,
    period: f64,
) -> Option<VmasVel> {
    let d = pos.distance(goal);
    let usable = d.is_finite() && d <= RANGE && v_max.is_finite() && v_max > 0.0;
    if !usable {
        return None;
    }
    let clear = neighbors
        .iter()
        .all(|n| to_segment(n.pos, pos, goal) >= alpha_safe)
        && obstacles
            .iter()
            .all(|o| to_segment(o.center, pos, goal) - o.radius >= alpha_safe);
    if !clear {
        return None;
    }
    if d < 1e-9 {
        return Some(VmasVel::ZERO);
    }
    let speed = v_max.min(d / (2.0 * period.max(1e-3)));
    Some(pos.to(goal) * (speed / d))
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
}

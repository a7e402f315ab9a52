//! The safety filter between any controller (learned or fallback) and the setpoint stream.
//!
//! In order: a non-finite command becomes a hold (zero velocity); speed is clamped to `v_max`;
//! toward each side of the geofence the outward speed is limited to what the vehicle can still
//! stop from before the fence (the bounds are where its centre stays), and within the margin
//! (`uav_radius` inside the fence) nothing moves outward at all; toward a neighbour (centre to
//! centre) or an obstacle surface at clearance `c`, the closing speed is limited to what the
//! vehicle can still stop from before reaching `α_safe`, less the speed at which the other one
//! is coming (each UAV takes the whole closing speed on itself), so within `α_safe` nothing
//! closes at all; there (less what the vehicle still covers before a new command takes hold,
//! see below) the filter asks for an opening speed instead, the shortfall over [`RESTORE_S`], so
//! a pair carried inside the envelope moves apart again. Both envelopes are [`brakeable_speed`]
//! of the distance left (to the fence, or `c − α_safe`): reacting after `t_r`, then braking at
//! `a`, the `v` with `v·t_r + v²/(2a) = distance`. Each limit is taken off in turn, the fence first, in up to four
//! rounds (where two meet at an angle, taking off one can leave a closing part on the other); a
//! command they still disagree on becomes a stop. Every limit but an opening one is a half-plane
//! of velocities that holds zero; an opening can lengthen the command, so the result is scaled
//! back to the command's speed (which keeps every other limit and leaves the opening part
//! opening). The output therefore closes on nothing within `α_safe`, keeps every envelope, and
//! never adds speed: `|out| ≤ min(|in|, v_max)` always holds. A command of zero stays zero: a UAV
//! holding still opens no gap (the one that moves does).
//!
//! A neighbour (or an obstacle's centre) at the vehicle's own position, where the line between
//! the two is undefined, is guarded along [`coincident_away`]: the relative velocity, which the
//! other UAV sees reversed, or with none a fixed half-plane both keep out of.
//!
//! [`filter_tracking`] also knows the vehicle's measured velocity. An autopilot's velocity loop
//! follows a new setpoint to first order, so a vehicle closing at `u` (its own measured closing
//! speed plus the other's approach, or its measured speed toward a fence side) still covers
//! about `u·lag` before a lower command takes hold. That distance comes off the margin first.
//! Without it, the vehicle decelerates only as fast as each step's slightly lower limit asks and
//! runs past the envelope: in the simulator the learned policy's closest pairs came to
//! 1.16–1.34 m at 20 UAVs with α_safe = 1.5 m (docs/scale.md); at the fence, a vehicle at full
//! speed whose outward speed was only removed within `uav_radius` of it ran through it.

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

/// One constraint on the output: `n` is the unit vector pointing away from what is guarded, and
/// the output's speed along `-n` may be at most `allowed`.
#[derive(Debug, Clone, Copy)]
struct Limit {
    n: VmasVel,
    allowed: f64,
}

/// The direction away from something at the same position as the vehicle (closer than
/// [`COINCIDENT`]), where the line between the two is undefined: along the relative velocity,
/// own (measured; unknown counts as still) minus the other's. The other UAV, applying the same
/// rule to the same two velocities, gets the opposite direction, so the two move apart. With no
/// relative motion either (a [`Neighbor`] carries no identity to break the tie), both keep out
/// of the same half-plane, `x < 0`: deterministic and finite, and neither may follow the other
/// through it.
pub fn coincident_away(own: VmasVel, other: VmasVel) -> VmasVel {
    let r = own - other;
    let len = r.norm();
    if len.is_finite() && len > 1e-9 {
        r * (1.0 / len)
    } else {
        VmasVel::new(1.0, 0.0)
    }
}

/// Centre distances at or below this count as the same position (see [`coincident_away`]).
pub const COINCIDENT: f64 = 1e-12;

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
    // What the vehicle covers toward `n`'s back side before a new command takes hold.
    let reserve = |n: VmasVel| vel.map_or(0.0, |u| (-u.dot(n)).max(0.0) * lag);
    // `approach` is how fast the other one is coming at us along the line between us: both UAVs
    // apply the same rule, and each takes the whole closing speed on itself.
    let own = vel.unwrap_or(VmasVel::ZERO);
    let guard = |center: VmasPos, clearance: f64, other_vel: VmasVel| {
        let away = center.to(pos);
        let d = away.norm();
        let n = if d <= COINCIDENT {
            coincident_away(own, other_vel)
        } else {
            away * (1.0 / d)
        };
        let approach = other_vel.dot(n).max(0.0);
        // Covered before a new command takes hold: both closings, for one time constant.
        let ahead = vel.map_or(0.0, |_| reserve(n) + approach * lag);
        let margin = clearance - lim.alpha_safe - ahead;
        let allowed = if margin < 0.0 {
            // Inside the envelope (or about to be carried into it): open again.
            -(-margin / RESTORE_S).min(lim.v_max)
        } else {
            (brakeable_speed(margin, lim.brake_accel, lim.reaction) - approach).max(0.0)
        };
        (Limit { n, allowed }, Kind::Separation)
    };
    let limits: Vec<(Limit, Kind)> = fence_limits(pos, lim, reserve)
        .into_iter()
        .map(|l| (l, Kind::Fence))
        .chain(
            neighbors
                .iter()
                .map(|n| guard(n.pos, n.pos.distance(pos), n.vel)),
        )
        .chain(
            obstacles
                .iter()
                .map(|o| guard(o.center, o.center.distance(pos) - o.radius, VmasVel::ZERO)),
        )
        .filter(|(l, _)| l.allowed < lim.v_max)
        .collect();
    // Each limit is a half-plane of velocities that holds zero, so taking off one closing part
    // after another never adds speed; when two meet at an angle, one can leave a closing part on
    // another: go round again, and stop if that does not settle it.
    for _ in 0..PASSES {
        let mut changed = false;
        for (l, kind) in &limits {
            let (nv, c) = limit_closing(v, l.n, l.allowed);
            if c {
                v = nv;
                changed = true;
                kind.mark(&mut iv);
            }
        }
        if !changed {
            break;
        }
    }
    // An opening asked for can lengthen the command: keep its speed (the restoring part shrinks
    // with it but stays opening, and every other limit is a half-plane holding zero).
    let budget = cmd.norm().min(lim.v_max);
    if v.norm() > budget {
        v = v.clamp_norm(budget);
    }
    if let Some((_, kind)) = limits
        .iter()
        .find(|(l, _)| -v.dot(l.n) > l.allowed.max(0.0) + 1e-12)
    {
        v = VmasVel::ZERO;
        kind.mark(&mut iv);
    }
    (v, iv)
}

/// Rounds of the limits before a command they still disagree on becomes a stop.
const PASSES: usize = 4;

/// Inside `α_safe` (less what the vehicle still covers before a new command takes hold), the
/// filter asks for an opening speed of the shortfall over this time (VMAS seconds), at most
/// `v_max` and never more than the command's own speed. Only forbidding closing there is not
/// enough: between two UAVs passing each other the line between them turns, so a velocity that
/// was square to it a step ago closes a little now, and a lagging vehicle never catches up with
/// the limit (at 50 UAVs a pair sat 1.38 m apart for seconds with α_safe = 1.5 m).
pub const RESTORE_S: f64 = 0.5;

#[derive(Debug, Clone, Copy)]
enum Kind {
    Fence,
    Separation,
}

impl Kind {
    fn mark(self, iv: &mut Interventions) {
        match self {
            Kind::Fence => iv.geofence = true,
            Kind::Separation => iv.separation = true,
        }
    }
}

/// The geofence as four limits, one per side: toward a side `c` away, the outward speed is what
/// can still be braked within `c` after the reserve (see the module documentation), so the
/// vehicle's centre stops before the fence; within the margin (`uav_radius` inside the fence) or
/// beyond the fence, nothing outward at all.
fn fence_limits(pos: VmasPos, lim: &SafetyLimits, reserve: impl Fn(VmasVel) -> f64) -> [Limit; 4] {
    let [x0, y0, x1, y1] = lim.bounds;
    [
        (pos.x - x0, VmasVel::new(1.0, 0.0)),
        (x1 - pos.x, VmasVel::new(-1.0, 0.0)),
        (pos.y - y0, VmasVel::new(0.0, 1.0)),
        (y1 - pos.y, VmasVel::new(0.0, -1.0)),
    ]
    .map(|(c, n)| Limit {
        n,
        allowed: if c <= lim.uav_radius {
            0.0
        } else {
            brakeable_speed(c - reserve(n), lim.brake_accel, lim.reaction)
        },
    })
}

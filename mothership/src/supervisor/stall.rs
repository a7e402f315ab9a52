//! Stalls: a UAV short of its goal that has stopped getting closer to it.
//!
//! A reactive policy and the safety filter can hold a UAV still: beside a neighbour hovering on
//! its goal with the only way in narrower than `2·α_safe` (the evaluation's seed 34), or between
//! an obstacle and the geofence (seed 26). The supervisor sees it from the states it receives
//! and resolves it in one of two ways (the η rule table's R6 and the pairwise exchange's
//! exception):
//!
//! * **goal swap with a parked neighbour**: the nearest operational UAV within
//!   [`PARKED_NEAR`]`·α_safe` that is already on its own goal takes the stalled UAV's goal and
//!   the stalled UAV takes its place, which it was beside. The two are then held out of the
//!   pairwise exchange for [`SWAP_HOLD`] (it would undo the swap at once: the parked one was at
//!   distance zero), and out of a second stall swap;
//! * with no parked neighbour and no other UAV within [`PARKED_NEAR`]`·α_safe` at all, **R6
//!   squeeze**: its η gets a smaller `α_safe` at a lower `v_max` until it moves again (see
//!   `eta.rs`). The squeeze is for the static world (an obstacle, the geofence): beside another
//!   UAV it would bring two airframes inside the fleet's `α_safe` (at 50 UAVs every pair that
//!   came closer than 1.5 m had a squeezed member), so a jam is left to clear, or to the bridge's
//!   stall escape.
//!
//! Only UAVs in the mission phase count (on the ground, priming, climbing or landing a UAV makes
//! no horizontal progress and is not stalled). [`StallWatch`] is the bookkeeping: per UAV, when
//! it last got [`PROGRESS`] closer to its goal.

use std::collections::BTreeMap;
use std::time::Duration;

/// A UAV that has not got this much closer to its goal (VMAS units) for [`STALL_AFTER`] …
pub const PROGRESS: f64 = 0.02;
/// … is stalled.
pub const STALL_AFTER: Duration = Duration::from_secs(3);
/// A parked neighbour counts for a swap within this many `α_safe` of the stalled UAV.
pub const PARKED_NEAR: f64 = 2.5;
/// How long a swapped pair keeps its swap (no pairwise exchange, no second stall swap).
pub const SWAP_HOLD: Duration = Duration::from_secs(10);

/// Per UAV: the distance to its goal at its last progress and when that was.
#[derive(Debug, Clone, Default)]
pub struct StallWatch {
    marks: BTreeMap<u8, (Duration, f64)>,
    held: BTreeMap<u8, Duration>,
}

impl StallWatch {
    /// Records that `id` is `dist` from its goal at `now`; whether it is stalled (and not
    /// within `goal_radius` of it).
    pub fn observe(&mut self, now: Duration, id: u8, dist: f64, goal_radius: f64) -> bool {
        if !dist.is_finite() || dist <= goal_radius {
            self.marks.insert(id, (now, dist.max(0.0)));
            return false;
        }
        let mark = self.marks.entry(id).or_insert((now, dist));
        if dist < mark.1 - PROGRESS || dist > mark.1 + 2.0 * PROGRESS {
            // Closer (progress), or farther (a detour, or a new goal): counting starts again.
            *mark = (now, dist);
            return false;
        }
        now.saturating_sub(mark.0) >= STALL_AFTER
    }

    /// Forgets `id`'s progress (its goal changed).
    pub fn reset(&mut self, id: u8) {
        self.marks.remove(&id);
    }

    /// Holds `id` out of the pairwise exchange and of another stall swap until `until`.
    pub fn hold(&mut self, id: u8, until: Duration) {
        self.held.insert(id, until);
    }

    /// Whether `id` is held at `now`.
    pub fn held(&self, id: u8, now: Duration) -> bool {
        self.held.get(&id).is_some_and(|t| now < *t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: f64) -> Duration {
        Duration::from_secs_f64(x)
    }

    #[test]
    fn a_uav_that_stops_short_of_its_goal_is_stalled_after_the_delay() {
        let mut w = StallWatch::default();
        assert!(!w.observe(s(0.0), 1, 1.0, 0.05));
        assert!(!w.observe(s(1.0), 1, 0.5, 0.05), "progress");
        assert!(!w.observe(s(2.0), 1, 0.49, 0.05));
        assert!(!w.observe(s(3.9), 1, 0.49, 0.05));
        assert!(w.observe(s(4.0), 1, 0.495, 0.05), "3 s without progress");
    }

    #[test]
    fn on_its_goal_or_moving_it_is_not_stalled() {
        let mut w = StallWatch::default();
        for k in 0..20 {
            assert!(!w.observe(s(f64::from(k)), 1, 0.01, 0.05), "on the goal");
            assert!(
                !w.observe(s(f64::from(k)), 2, 2.0 - 0.05 * f64::from(k), 0.05),
                "closing"
            );
        }
        // Going round an obstacle: farther first, then closer.
        assert!(!w.observe(s(30.0), 3, 1.0, 0.05));
        assert!(!w.observe(s(32.0), 3, 1.1, 0.05));
        assert!(!w.observe(s(34.5), 3, 1.09, 0.05));
        assert!(!w.observe(s(f64::NAN.max(35.0)), 3, f64::NAN, 0.05));
    }

    #[test]
    fn a_hold_expires() {
        let mut w = StallWatch::default();
        w.hold(4, s(10.0));
        assert!(w.held(4, s(9.9)) && !w.held(4, s(10.0)) && !w.held(5, s(0.0)));
    }
}

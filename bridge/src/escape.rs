//! The learned controller's onboard stall escape: when the policy (through the terminal approach
//! and the safety filter) has stopped getting the UAV closer to its goal, the deterministic
//! [`Navigator`](crate::navigator::Navigator) flies until it has, then the policy again.
//!
//! A reactive policy can hold a UAV still: beside a silent (lost) UAV it was never trained to go
//! round, or beside a neighbour hovering next to its goal. With a mothership the supervisor sees
//! it first (after its `STALL_AFTER`, 3 s) and swaps goals or squeezes η; without one, or when
//! that has not helped, the UAV must get out by itself. The navigator plans around stationary
//! neighbours and obstacles (soft keepouts: a path always exists), so it is what flies the way
//! out. Only the learned controller escapes; the navigator is its own fallback.
//!
//! [`StallEscape`] is the sans-IO bookkeeping, in VMAS seconds and units: the bridge and
//! `laei eval`'s LAEI call it with the same inputs each control step.

use crate::navigator::NeighborInfo;
use laei_transforms::VmasPos;

/// No progress of this much toward the goal (VMAS units) …
pub const PROGRESS: f64 = 0.02;
/// … for this long (VMAS s) is a stall. Longer than the supervisor's 3 s, so that a mothership's
/// goal swap or η squeeze acts first.
pub const ESCAPE_AFTER_S: f64 = 6.0;
/// The escape ends once the UAV is this much closer to its goal (VMAS units) than where it began,
/// or at the goal, or when the goal changes.
pub const RELEASE: f64 = 0.3;
/// Steps further apart than this (VMAS s: the UAV held, or left the mission phase) start the
/// count again: time not flown is not time stalled.
const GAP_S: f64 = 1.0;

/// A neighbour slower than this fraction of `v_max` is planned around while escaping.
pub const SLOW: f64 = 0.2;

/// The neighbours as the navigator sees them while escaping: besides the stationary ones (lost,
/// or holding on their goals), any slower than [`SLOW`]`·v_max` is planned around, not only
/// avoided. Two UAVs that have stalled against each other (head-on beside the geofence, each
/// goal behind the other) then both plan a way round instead of pushing into each other.
pub fn escape_neighbors(neighbors: &[NeighborInfo], v_max: f64) -> Vec<NeighborInfo> {
    neighbors
        .iter()
        .map(|n| NeighborInfo {
            stationary: n.stationary || n.vel.norm() < SLOW * v_max,
            ..*n
        })
        .collect()
}

/// Who flies this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pilot {
    Policy,
    /// The navigator, escaping a stall.
    Navigator,
}

/// A change worth telling the operator about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Change {
    /// A stall began an escape, `dist` from the goal.
    Started { dist: f64 },
    /// The escape ended (the UAV got [`RELEASE`] closer, reached its goal, or was given another).
    Ended { dist: f64 },
}

#[derive(Debug, Clone, Default)]
pub struct StallEscape {
    goal: Option<VmasPos>,
    /// Distance to the goal at the last progress, and when (VMAS s).
    mark: Option<(f64, f64)>,
    /// The distance to the goal when the escape began.
    escaping_from: Option<f64>,
    escapes: u64,
    last_t: Option<f64>,
}

impl StallEscape {
    pub fn new() -> Self {
        Self::default()
    }

    /// How many escapes have begun.
    pub fn escapes(&self) -> u64 {
        self.escapes
    }

    /// Whether an escape is under way.
    pub fn escaping(&self) -> bool {
        self.escaping_from.is_some()
    }

    /// The UAV is at `pos` at time `t` (VMAS s) with `goal`: who flies this step, and what
    /// changed.
    pub fn step(
        &mut self,
        t: f64,
        pos: VmasPos,
        goal: VmasPos,
        goal_radius: f64,
    ) -> (Pilot, Option<Change>) {
        let dist = pos.distance(goal);
        if !(dist.is_finite() && t.is_finite()) {
            return (Pilot::Policy, None);
        }
        let gap = self.last_t.is_none_or(|last| t - last > GAP_S);
        self.last_t = Some(t);
        let mut change = None;
        if gap && self.escaping_from.is_none() {
            self.mark = Some((t, dist));
        }
        if self.goal != Some(goal) || dist <= goal_radius {
            self.goal = Some(goal);
            self.mark = Some((t, dist));
            if self.escaping_from.take().is_some() {
                change = Some(Change::Ended { dist });
            }
            return (Pilot::Policy, change);
        }
        if let Some(from) = self.escaping_from {
            if dist <= from - RELEASE {
                self.escaping_from = None;
                self.mark = Some((t, dist));
                return (Pilot::Policy, Some(Change::Ended { dist }));
            }
            return (Pilot::Navigator, None);
        }
        let mark = self.mark.get_or_insert((t, dist));
        if dist < mark.1 - PROGRESS || dist > mark.1 + 2.0 * PROGRESS {
            // Closer, or farther (a detour): counting starts again.
            *mark = (t, dist);
            return (Pilot::Policy, None);
        }
        if t - mark.0 >= ESCAPE_AFTER_S {
            self.escaping_from = Some(dist);
            self.escapes += 1;
            change = Some(Change::Started { dist });
            return (Pilot::Navigator, change);
        }
        (Pilot::Policy, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64) -> VmasPos {
        VmasPos::new(x, 0.0)
    }

    const GOAL: VmasPos = VmasPos { x: 1.0, y: 0.0 };

    #[test]
    fn progress_keeps_the_policy_flying() {
        let mut e = StallEscape::new();
        for k in 0..200 {
            let t = f64::from(k) * 0.1;
            let (pilot, change) = e.step(t, p(-1.0 + 0.01 * f64::from(k)), GOAL, 0.05);
            assert_eq!((pilot, change), (Pilot::Policy, None), "t = {t}");
        }
        assert_eq!(e.escapes(), 0);
    }

    #[test]
    fn a_stall_hands_to_the_navigator_until_the_uav_is_closer() {
        let mut e = StallEscape::new();
        let mut t = 0.0;
        let mut started = None;
        while t < 10.0 {
            let (pilot, change) = e.step(t, p(0.0), GOAL, 0.05);
            if let Some(Change::Started { dist }) = change {
                assert!((dist - 1.0).abs() < 1e-9);
                started = Some(t);
            }
            assert_eq!(pilot == Pilot::Navigator, started.is_some(), "t = {t}");
            t += 0.1;
        }
        let at = started.expect("an escape");
        assert!((at - ESCAPE_AFTER_S).abs() < 0.11, "began at {at}");
        // Not yet released a little closer …
        assert_eq!(e.step(t, p(0.2), GOAL, 0.05), (Pilot::Navigator, None));
        // … released RELEASE closer than it began.
        let (pilot, change) = e.step(t + 0.1, p(RELEASE + 0.01), GOAL, 0.05);
        assert_eq!(pilot, Pilot::Policy);
        assert!(matches!(change, Some(Change::Ended { .. })));
        assert_eq!(e.escapes(), 1);
        // The policy gets a whole new count before another escape.
        assert_eq!(
            e.step(t + 1.0, p(RELEASE + 0.01), GOAL, 0.05).0,
            Pilot::Policy
        );
    }

    #[test]
    fn a_new_goal_or_the_goal_ends_an_escape() {
        let mut e = StallEscape::new();
        for k in 0..=61 {
            let _ = e.step(f64::from(k) * 0.1, p(0.0), GOAL, 0.05);
        }
        assert!(e.escaping());
        let other = VmasPos::new(0.0, 1.0);
        let (pilot, change) = e.step(6.2, p(0.0), other, 0.05);
        assert_eq!(pilot, Pilot::Policy);
        assert!(matches!(change, Some(Change::Ended { .. })));
        for k in 0..=61 {
            let _ = e.step(6.3 + f64::from(k) * 0.1, p(0.0), other, 0.05);
        }
        assert!(e.escaping());
        let (pilot, change) = e.step(20.0, VmasPos::new(0.0, 0.97), other, 0.05);
        assert_eq!(pilot, Pilot::Policy);
        assert!(matches!(change, Some(Change::Ended { .. })));
    }

    #[test]
    fn time_not_flown_is_not_time_stalled() {
        let mut e = StallEscape::new();
        let _ = e.step(0.0, p(0.0), GOAL, 0.05);
        // Held (no control steps) for a minute, then flying again from the same place.
        for k in 0..50 {
            let t = 60.0 + f64::from(k) * 0.1;
            assert_eq!(e.step(t, p(0.0), GOAL, 0.05).0, Pilot::Policy, "t = {t}");
        }
    }

    #[test]
    fn at_the_goal_is_never_a_stall() {
        let mut e = StallEscape::new();
        for k in 0..300 {
            let (pilot, _) = e.step(f64::from(k) * 0.1, p(0.98), GOAL, 0.05);
            assert_eq!(pilot, Pilot::Policy);
        }
    }

    #[test]
    fn non_finite_input_changes_nothing() {
        let mut e = StallEscape::new();
        assert_eq!(e.step(f64::NAN, p(0.0), GOAL, 0.05), (Pilot::Policy, None));
        assert_eq!(
            e.step(0.0, VmasPos::new(f64::NAN, 0.0), GOAL, 0.05),
            (Pilot::Policy, None)
        );
        assert_eq!(e.escapes(), 0);
    }
}

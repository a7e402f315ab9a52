//! The neighbour table: the last state of each peer (from its `LAEI_UAV_STATE` on the swarm
//! link, `laei-proto`) with its age.

use laei_proto::dialect::{LAEI_UAV_STATE_DATA, LaeiUavFlags};
use laei_transforms::{VmasPos, VmasVel};
use std::collections::BTreeMap;
use std::time::Duration;

/// One peer's state as its bridge published it (VMAS frame).
#[derive(Debug, Clone, PartialEq)]
pub struct SwarmState {
    pub id: u32,
    /// The sender's clock (seconds since its start), for ordering.
    pub t: f64,
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub goal: [f64; 2],
    pub at_goal: bool,
    /// Flying the mission (offboard, under its bridge's control).
    pub operational: bool,
    pub px4_ok: bool,
    pub flags: LaeiUavFlags,
}

impl SwarmState {
    pub fn pos(&self) -> VmasPos {
        VmasPos::new(self.pos[0], self.pos[1])
    }
    pub fn vel(&self) -> VmasVel {
        VmasVel::new(self.vel[0], self.vel[1])
    }

    /// From the wire; `None` when a number is not finite.
    pub fn from_mavlink(m: &LAEI_UAV_STATE_DATA) -> Option<SwarmState> {
        let nums = [m.x, m.y, m.vx, m.vy, m.goal_x, m.goal_y];
        if nums.iter().any(|x| !x.is_finite()) {
            return None;
        }
        Some(SwarmState {
            id: u32::from(m.uav_id),
            t: f64::from(m.time_boot_ms) / 1000.0,
            pos: [f64::from(m.x), f64::from(m.y)],
            vel: [f64::from(m.vx), f64::from(m.vy)],
            goal: [f64::from(m.goal_x), f64::from(m.goal_y)],
            at_goal: m.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_GOAL_REACHED),
            operational: m.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL),
            px4_ok: m.flags.contains(LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK),
            flags: m.flags,
        })
    }
}

#[derive(Debug, Clone)]
struct Entry {
    state: SwarmState,
    received: Duration,
}

/// The last known state of every peer.
/// A peer silent this long is forgotten: its last position says nothing of where it is now (a
/// vehicle that lost its link flies its own failsafe), and until then it is kept, as a static
/// obstacle once stale.
pub const NEIGHBOR_EXPIRY: Duration = Duration::from_secs(30);

#[derive(Debug, Clone, Default)]
pub struct NeighborTable {
    peers: BTreeMap<u32, Entry>,
    own_id: u32,
    /// The fleet's other UAV ids; empty: any id (tests, tools).
    allowed: Vec<u32>,
    rejected: u64,
    unknown: u64,
}

impl NeighborTable {
    pub fn new(own_id: u32) -> Self {
        Self {
            own_id,
            ..Default::default()
        }
    }

    /// Only these ids are neighbours (the fleet file's other UAVs): a state from any other id is
    /// refused and counted ([`NeighborTable::unknown`]), so no sender can plant phantom obstacles.
    pub fn with_allowed(mut self, ids: &[u32]) -> Self {
        self.allowed = ids.to_vec();
        self
    }

    /// Takes a peer's state; out-of-order (older `t`) states and our own echo are ignored, ids
    /// outside the fleet refused, and peers silent for [`NEIGHBOR_EXPIRY`] forgotten.
    pub fn update(&mut self, now: Duration, state: SwarmState) {
        if state.id == self.own_id {
            return;
        }
        if !self.allowed.is_empty() && !self.allowed.contains(&state.id) {
            self.unknown += 1;
            return;
        }
        self.peers
            .retain(|_, e| now.saturating_sub(e.received) <= NEIGHBOR_EXPIRY);
        if let Some(e) = self.peers.get(&state.id)
            && state.t < e.state.t
            && now.saturating_sub(e.received) < Duration::from_secs(5)
        {
            return;
        }
        self.peers.insert(
            state.id,
            Entry {
                state,
                received: now,
            },
        );
    }

    pub fn reject(&mut self) {
        self.rejected += 1;
    }

    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// States refused because their id is not one of the fleet's UAVs.
    pub fn unknown(&self) -> u64 {
        self.unknown
    }

    /// Every peer heard within [`NEIGHBOR_EXPIRY`], with the age of its last state.
    pub fn all(&self, now: Duration) -> impl Iterator<Item = (&SwarmState, Duration)> {
        self.peers
            .values()
            .map(move |e| (&e.state, now.saturating_sub(e.received)))
            .filter(|(_, age)| *age <= NEIGHBOR_EXPIRY)
    }

    pub fn len(&self) -> usize {
        self.peers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(id: u32, t: f64) -> SwarmState {
        SwarmState {
            id,
            t,
            pos: [0.0, 0.0],
            vel: [0.0, 0.0],
            goal: [0.0, 0.0],
            at_goal: false,
            operational: true,
            px4_ok: true,
            flags: LaeiUavFlags::empty(),
        }
    }

    #[test]
    fn only_the_fleets_ids_are_neighbours() {
        let mut n = NeighborTable::new(1).with_allowed(&[2, 3]);
        n.update(Duration::ZERO, state(2, 0.0));
        // A phantom (any id on an unsigned link) is refused and counted, not an obstacle.
        for id in [4, 77, 249] {
            n.update(Duration::ZERO, state(id, 0.0));
        }
        n.update(Duration::ZERO, state(1, 0.0));
        assert_eq!(n.len(), 1);
        assert_eq!(n.unknown(), 3);
    }

    #[test]
    fn a_silent_peer_is_kept_as_stale_then_forgotten() {
        let mut n = NeighborTable::new(1).with_allowed(&[2, 3]);
        n.update(Duration::ZERO, state(2, 0.0));
        let just = NEIGHBOR_EXPIRY;
        assert_eq!(
            n.all(just).count(),
            1,
            "still an obstacle while it may be there"
        );
        let later = NEIGHBOR_EXPIRY + Duration::from_millis(1);
        assert_eq!(n.all(later).count(), 0);
        // The next update drops it from the table too.
        n.update(later, state(3, 1.0));
        assert_eq!(n.len(), 1);
        assert!(n.all(later).all(|(s, _)| s.id == 3));
    }
}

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
#[derive(Debug, Clone, Default)]
pub struct NeighborTable {
    peers: BTreeMap<u32, Entry>,
    own_id: u32,
    rejected: u64,
}

impl NeighborTable {
    pub fn new(own_id: u32) -> Self {
        Self {
            own_id,
            ..Default::default()
        }
    }

    /// Takes a peer's state; out-of-order (older `t`) states and our own echo are ignored.
    pub fn update(&mut self, now: Duration, state: SwarmState) {
        if state.id == self.own_id {
            return;
        }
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

    /// Every peer ever heard, with the age of its last state.
    pub fn all(&self, now: Duration) -> impl Iterator<Item = (&SwarmState, Duration)> {
        self.peers
            .values()
            .map(move |e| (&e.state, now.saturating_sub(e.received)))
    }

    pub fn len(&self) -> usize {
        self.peers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }
}

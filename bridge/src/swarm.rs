//! The interim swarm state exchange: each bridge sends a small JSON datagram with its state (VMAS
//! frame) to every configured endpoint; a relay, a supervisor or a broadcast address passes it on.
//! The neighbour table keeps the last state of each peer with its age. (The LAEI MAVLink dialect
//! replaces the wire format later; the table stays.)

use laei_transforms::{VmasPos, VmasVel};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;

/// Wire format version.
pub const SWARM_VERSION: u32 = 1;

/// One UAV's state as its bridge publishes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmState {
    pub v: u32,
    pub id: u32,
    /// The sender's clock (seconds since its start), for ordering.
    pub t: f64,
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub goal: [f64; 2],
    pub at_goal: bool,
    /// Flying the mission (offboard, under this bridge's control).
    pub operational: bool,
    pub px4_ok: bool,
    pub phase: String,
}

impl SwarmState {
    pub fn pos(&self) -> VmasPos {
        VmasPos::new(self.pos[0], self.pos[1])
    }
    pub fn vel(&self) -> VmasVel {
        VmasVel::new(self.vel[0], self.vel[1])
    }

    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).unwrap_or_default()
    }

    /// Decodes a datagram; anything malformed, of another version or with non-finite numbers is
    /// refused.
    pub fn decode(bytes: &[u8]) -> Result<SwarmState, String> {
        let s: SwarmState = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
        if s.v != SWARM_VERSION {
            return Err(format!(
                "swarm message version {} (expected {SWARM_VERSION})",
                s.v
            ));
        }
        let nums = [
            s.t, s.pos[0], s.pos[1], s.vel[0], s.vel[1], s.goal[0], s.goal[1],
        ];
        if nums.iter().any(|x| !x.is_finite()) {
            return Err("non-finite number in swarm state".into());
        }
        Ok(s)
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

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
    /// When the state was sent, on our clock: received, less how long it waited on the way
    /// beyond the quickest delivery seen from this peer (see [`NeighborTable::update`]).
    sent: Duration,
    /// The least `our clock − its clock` (s) seen from this peer: the quickest delivery.
    floor: f64,
    /// Our clock at the last update (for the floor's creep).
    heard: Duration,
}

/// How fast the quickest-delivery floor may rise (s per s): follows the two clocks' drift and a
/// path that became slower for good, far slower than any queue builds.
const FLOOR_CREEP: f64 = 1e-3;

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
    ///
    /// A state's age counts the time it waited on the way: `now − t` (our clock less the
    /// sender's, which share no epoch) is the path's delay plus a constant, so its excess over
    /// the least value seen from that peer is how much longer than the quickest delivery this
    /// one took, queued in a relay or a radio. The state is dated that much earlier, and the
    /// control loop carries it forward by that age (or holds it as stale) instead of placing a
    /// peer where it was that long ago. Found at 50 UAVs, where the lab's relay fell behind its
    /// load: a converging pair came to 1.30 m with α_safe = 1.5 m, each flying on the other's
    /// delayed position.
    pub fn update(&mut self, now: Duration, state: SwarmState) {
        if state.id == self.own_id {
            return;
        }
        if !self.allowed.is_empty() && !self.allowed.contains(&state.id) {
            self.unknown += 1;
            return;
        }
        self.peers
            .retain(|_, e| now.saturating_sub(e.heard) <= NEIGHBOR_EXPIRY);
        let offset = now.as_secs_f64() - state.t;
        let mut floor = offset;
        if let Some(e) = self.peers.get(&state.id) {
            if state.t >= e.state.t {
                // The same run of the sender (its clock went on): keep its floor, crept up.
                let creep = FLOOR_CREEP * now.saturating_sub(e.heard).as_secs_f64();
                floor = (e.floor + creep).min(offset);
            } else if now.saturating_sub(e.heard) < Duration::from_secs(5) {
                return;
            }
        }
        let waited = (offset - floor).clamp(0.0, NEIGHBOR_EXPIRY.as_secs_f64());
        let sent = now.saturating_sub(Duration::from_secs_f64(waited));
        self.peers.insert(
            state.id,
            Entry {
                state,
                sent,
                floor,
                heard: now,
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
            .map(move |e| (&e.state, now.saturating_sub(e.sent)))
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

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    fn age_of(n: &NeighborTable, id: u32, now: Duration) -> Duration {
        n.all(now)
            .find(|(s, _)| s.id == id)
            .map(|(_, a)| a)
            .unwrap_or(Duration::MAX)
    }

    #[test]
    fn a_state_that_waited_on_the_way_is_that_much_older() {
        // The sender's clock is 1000 s ahead of ours: only differences in delay count.
        let mut n = NeighborTable::new(1);
        for k in 0..50u64 {
            n.update(ms(100 * k + 5), state(2, 1000.0 + 0.1 * k as f64));
            assert!(age_of(&n, 2, ms(100 * k + 5)) < ms(1));
        }
        // The next one sat 300 ms in a relay's queue.
        n.update(ms(5000 + 305), state(2, 1005.0));
        let age = age_of(&n, 2, ms(5305));
        assert!(age >= ms(299) && age <= ms(301), "{age:?}");
        // Quick again: fresh again.
        n.update(ms(5405), state(2, 1005.4));
        assert!(age_of(&n, 2, ms(5405)) < ms(1));
    }

    #[test]
    fn a_restarted_sender_starts_a_new_floor() {
        let mut n = NeighborTable::new(1);
        n.update(ms(10_000), state(2, 10.0));
        // Silent for 6 s, then back with its clock from zero: a new run, not a 16 s delay.
        n.update(ms(16_000), state(2, 0.5));
        assert!(age_of(&n, 2, ms(16_000)) < ms(1));
        // And the floor creeps up with time (a slower path for good is not a queue forever).
        let mut n = NeighborTable::new(1);
        n.update(ms(0), state(2, 0.0));
        for k in 1..=600u64 {
            // Every delivery from now on 50 ms slower than the first.
            n.update(ms(100 * k + 50), state(2, 0.1 * k as f64));
        }
        assert!(age_of(&n, 2, ms(60_050)) < ms(1));
    }
}

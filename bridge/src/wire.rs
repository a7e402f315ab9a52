//! The UAV's swarm messages as they go on the wire: its periodic `LAEI_UAV_STATE` and its
//! `LAEI_ACK` to guidance and commands. The bridge core and the in-process evaluation
//! (`laei-sim`'s supervised loop) both encode through here, so the supervisor they are tested
//! against reads the same bytes.

use crate::guidance::{Assignment, Outcome, Refusal};
use laei_proto::dialect as ld;
use laei_proto::dialect::{LaeiAckResult, LaeiUavFlags};
use laei_transforms::{VmasPos, VmasVel};
use std::time::Duration;

/// What one `LAEI_UAV_STATE` says, typed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateReport {
    /// The sender's clock.
    pub now: Duration,
    pub uav_id: u8,
    pub pos: VmasPos,
    pub vel: VmasVel,
    /// The goal it flies to and the guidance it came with.
    pub assignment: Assignment,
    pub flags: LaeiUavFlags,
    /// Since the last guidance from its leader (`None`: never).
    pub guidance_age: Option<Duration>,
    pub phase: ld::LaeiPhase,
    /// Percent, -1 unknown (MAVLink's `battery_remaining`).
    pub battery_pct: i8,
    pub link_quality_pct: u8,
    pub checks_passed: ld::LaeiCheck,
    pub checks_failed: ld::LaeiCheck,
    pub px4_custom_mode: u32,
    pub yield_reason: ld::LaeiYieldReason,
    pub fleet_hash: u32,
}

impl StateReport {
    /// A UAV flying its mission under offboard control, all checks aside (what the in-process
    /// evaluation's UAVs report).
    pub fn flying(now: Duration, uav_id: u8, pos: VmasPos, vel: VmasVel, a: Assignment) -> Self {
        Self {
            now,
            uav_id,
            pos,
            vel,
            assignment: a,
            flags: LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL
                | LaeiUavFlags::LAEI_UAV_FLAGS_OFFBOARD
                | LaeiUavFlags::LAEI_UAV_FLAGS_ARMED
                | LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK,
            guidance_age: None,
            phase: ld::LaeiPhase::LAEI_PHASE_MISSION,
            battery_pct: 100,
            link_quality_pct: 100,
            checks_passed: ld::LaeiCheck::empty(),
            checks_failed: ld::LaeiCheck::empty(),
            px4_custom_mode: 0,
            yield_reason: ld::LaeiYieldReason::LAEI_YIELD_REASON_NONE,
            fleet_hash: 0,
        }
    }

    /// On the wire: positions and velocities as f32, the clock in ms, the guidance age in
    /// tenths of a second (65534 at most, 65535 for never).
    #[must_use]
    pub fn to_mavlink(&self) -> ld::MavMessage {
        let a = self.assignment;
        ld::MavMessage::LAEI_UAV_STATE(ld::LAEI_UAV_STATE_DATA {
            time_boot_ms: self.now.as_millis().min(u128::from(u32::MAX)) as u32,
            x: self.pos.x as f32,
            y: self.pos.y as f32,
            vx: self.vel.x as f32,
            vy: self.vel.y as f32,
            goal_x: a.goal.x as f32,
            goal_y: a.goal.y as f32,
            term: a.term,
            epoch: a.epoch,
            flags: self.flags,
            guidance_age_ds: self
                .guidance_age
                .map(|a| (a.as_secs_f64() * 10.0).min(65534.0) as u16)
                .unwrap_or(u16::MAX),
            uav_id: self.uav_id,
            goal_id: a.goal_id,
            phase: self.phase,
            battery_remaining: self.battery_pct,
            link_quality: self.link_quality_pct,
            checks_passed: self.checks_passed,
            checks_failed: self.checks_failed,
            px4_custom_mode: self.px4_custom_mode,
            yield_reason: self.yield_reason,
            fleet_hash: self.fleet_hash,
        })
    }
}

/// A `LAEI_ACK` of `msgid` (term, epoch or command sequence) with `result`.
#[must_use]
pub fn ack(uav_id: u8, msgid: u32, term: u32, epoch: u32, result: LaeiAckResult) -> ld::MavMessage {
    ld::MavMessage::LAEI_ACK(ld::LAEI_ACK_DATA {
        acked_msgid: msgid,
        term,
        epoch,
        uav_id,
        result,
    })
}

/// The `LAEI_ACK` a UAV sends for a piece of guidance handled with `outcome`: ACCEPTED for one
/// obeyed (or a duplicate of one), the refusal's reason for one refused, nothing to a supervisor
/// that is not its leader (not answering a rogue keeps it from learning much) and nothing for
/// what is not guidance.
#[must_use]
pub fn guidance_ack(
    uav_id: u8,
    msgid: u32,
    term: u32,
    epoch: u32,
    outcome: &Outcome,
) -> Option<ld::MavMessage> {
    let result = match outcome {
        Outcome::Obeyed | Outcome::Duplicate => LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED,
        Outcome::Refused(Refusal::NotLeader { .. }) => return None,
        Outcome::Refused(r) => r.ack_result(),
        Outcome::None | Outcome::Associated { .. } => return None,
    };
    Some(ack(uav_id, msgid, term, epoch, result))
}

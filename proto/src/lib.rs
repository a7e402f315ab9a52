//! The LAEI swarm link (`docs/swarm-link.md`): a MAVLink dialect generated at build time from
//! `message_definitions/laei.xml` (which includes MAVLink's `common.xml`), and a sans-IO codec
//! with MAVLink 2 signing.
//!
//! * [`dialect`]: the generated messages (`LAEI_UAV_STATE`, `LAEI_GOAL_ASSIGNMENT`, `LAEI_ETA`,
//!   `LAEI_SUPERVISOR_HEARTBEAT`, `LAEI_ACK`, `LAEI_MISSION_COMMAND`, and all of common).
//! * [`codec`]: frames in and out of datagrams, signing and verification, refusal counts.
//! * [`key`]: the shared key file.
//! * [`refusals`]: refusal log lines bounded per reason and interval.

#[allow(
    unexpected_cfgs,
    missing_debug_implementations,
    unused_imports,
    clippy::all,
    clippy::unwrap_used
)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/generated/mod.rs"));
}
pub mod codec;
pub mod eta;
pub mod key;
pub mod refusals;
pub mod stream_state;

pub use codec::{
    Codec, CodecStats, Frame, REORDER_SLOTS, REORDER_WINDOW, Rejected, signing_timestamp,
    signing_timestamp_now,
};
pub use generated::laei as dialect;
pub use key::SigningKey;
pub use mavlink_core::MavHeader;
pub use refusals::RefusalLog;
pub use stream_state::StreamState;

/// Component id the bridges send with (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const BRIDGE_COMPONENT: u8 = 191;
/// Component id the motherships send with (MAV_COMP_ID_MISSIONPLANNER).
pub const SUPERVISOR_COMPONENT: u8 = 190;

/// Message ids of the LAEI messages.
pub mod ids {
    pub const UAV_STATE: u32 = 52000;
    pub const GOAL_ASSIGNMENT: u32 = 52001;
    pub const ETA: u32 = 52002;
    pub const SUPERVISOR_HEARTBEAT: u32 = 52003;
    pub const ACK: u32 = 52004;
    pub const MISSION_COMMAND: u32 = 52005;
}

#[derive(Debug, thiserror::Error)]
pub enum ProtoError {
    #[error("cannot write the swarm key file {path}")]
    KeyWrite {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read the swarm key file {path}")]
    KeyFile {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("bad swarm key: {0}")]
    BadKey(String),
    #[error(
        "the swarm key file {path} is readable by group or others (mode {mode:03o}): `chmod 600 {path}`"
    )]
    KeyPermissions { path: String, mode: u32 },
}

/// Bit `id` of a 256-bit UAV set as carried in `LAEI_SUPERVISOR_HEARTBEAT.failed`.
pub fn set_bit(mask: &mut [u8; 32], id: u8) {
    mask[usize::from(id / 8)] |= 1 << (id % 8);
}

/// The ids set in a 256-bit UAV set.
pub fn bits(mask: &[u8; 32]) -> Vec<u8> {
    (0..=255u8)
        .filter(|id| mask[usize::from(id / 8)] & (1 << (id % 8)) != 0)
        .collect()
}

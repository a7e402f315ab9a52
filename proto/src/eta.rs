//! The η vector on the wire (`LAEI_ETA`, f32) and back (`laei_config::Guidance`, f64).

use crate::dialect::{LAEI_ETA_DATA, MavMessage};
use laei_config::Guidance;

/// `LAEI_ETA` for `target` (0: every UAV).
pub fn to_message(target: u8, term: u32, epoch: u32, e: &Guidance) -> MavMessage {
    MavMessage::LAEI_ETA(LAEI_ETA_DATA {
        term,
        epoch,
        alpha_safe: e.alpha_safe as f32,
        alpha_avoid: e.alpha_avoid as f32,
        v_max: e.v_max as f32,
        tau_comm: e.tau_comm as f32,
        tau_reassign: e.tau_reassign as f32,
        rho_recover: e.rho_recover as f32,
        target_uav: target,
    })
}

/// The η a `LAEI_ETA` carries (unchecked: see [`Guidance::check_bounds`]).
pub fn from_wire(e: &LAEI_ETA_DATA) -> Guidance {
    Guidance {
        alpha_safe: f64::from(e.alpha_safe),
        alpha_avoid: f64::from(e.alpha_avoid),
        v_max: f64::from(e.v_max),
        tau_comm: f64::from(e.tau_comm),
        tau_reassign: f64::from(e.tau_reassign),
        rho_recover: f64::from(e.rho_recover),
    }
}

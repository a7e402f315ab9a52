//! `laei bridge`: the companion-computer daemon that flies one PX4 vehicle.
//!
//! * [`offboard`]: the sans-IO core — PX4 link state, the offboard state machine, the control loop.
//! * [`controller`]: the deterministic local controller (goal seeking, Collision Avoidance
//!   Vector, obstacle repulsion), kept as fallback autonomy.
//! * [`learned`]: the learned policy (observation, ONNX, dynamics step to a velocity setpoint).
//! * [`planner`] and [`navigator`]: grid A* around the static world, followed by the controller.
//! * [`terminal`]: the last stretch to the goal flown directly when the way is clear (after the
//!   learned policy).
//! * [`safety`]: the safety filter every command passes.
//! * [`pipeline`]: one control step from the controller's command to the setpoint (terminal
//!   approach, safety filter), shared with the in-process evaluation.
//! * [`wire`]: the UAV's swarm messages (`LAEI_UAV_STATE`, `LAEI_ACK`) as they go on the wire,
//!   shared with the in-process evaluation.
//! * [`swarm`]: neighbour state exchange and the neighbour table.
//! * [`daemon`]: the tokio shell; [`ticker`]: its setpoint clock; [`latency`]: its
//!   constant-memory loop-latency histogram.

pub mod controller;
pub mod daemon;
pub mod escape;
pub mod guidance;
pub mod latency;
pub mod learned;
pub mod navigator;
pub mod offboard;
pub mod pipeline;
pub mod planner;
pub mod safety;
pub mod streams;
pub mod swarm;
pub mod terminal;
pub mod ticker;
pub mod wire;

pub use offboard::{Bridge, BridgeConfig, Checklist, Phase, YieldReason};

use controller::{CircleObstacle, Gains};
use laei_config::Fleet;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("fleet has no uav with id {0}")]
    NoSuchUav(u32),
    #[error(transparent)]
    Config(#[from] laei_config::ConfigError),
    #[error(transparent)]
    Link(#[from] laei_link::LinkError),
    #[error("cannot open {what}")]
    Socket {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the PX4 link task stopped")]
    LinkClosed,
}

impl BridgeConfig {
    /// The configuration of UAV `id` of `fleet`.
    pub fn from_fleet(fleet: &Fleet, id: u32) -> Result<Self, BridgeError> {
        let (index, uav) = fleet.uav(id).ok_or(BridgeError::NoSuchUav(id))?;
        Ok(BridgeConfig {
            id,
            px4_sysid: uav.sysid(),
            transform: fleet.transform_for(index)?,
            goal: uav.goal(),
            obstacles: fleet
                .obstacles
                .iter()
                .map(|o| CircleObstacle {
                    center: o.center(),
                    radius: o.radius,
                })
                .collect(),
            peers: fleet
                .uavs
                .iter()
                .map(|u| u.id)
                .filter(|u| *u != id)
                .collect(),
            mission: fleet.mission.clone(),
            guidance: fleet.guidance,
            control: fleet.control,
            px4: fleet.px4.clone(),
            gains: Gains::default(),
            auto_launch: false,
            fleet_hash: fleet.mission_hash(),
            signed: !fleet.swarm.key_file.trim().is_empty(),
            supervisors: vec![
                fleet.mothership.primary_sysid,
                fleet.mothership.backup_sysid,
            ],
            clock_window: fleet.swarm.clock_window_units(),
        })
    }
}

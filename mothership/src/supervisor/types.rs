//! The supervisor's inputs, outputs and state records.

use crate::eta::Eta;
use laei_config::{Fleet, MothershipConfig};
use laei_proto::dialect::*;
use laei_transforms::VmasPos;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// Configured role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Primary,
    Backup,
}

/// A goal: its id and position (VMAS).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub id: u8,
    pub pos: [f64; 2],
}

impl Goal {
    pub fn vmas(&self) -> VmasPos {
        VmasPos::new(self.pos[0], self.pos[1])
    }
}

/// What a restarted supervisor resumes from (and what the backup mirrors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Snapshot {
    pub format: String,
    pub term: u32,
    pub epoch: u32,
    /// Goal of each UAV id.
    pub goals: BTreeMap<u8, Goal>,
    pub failed: BTreeSet<u8>,
    pub eta: BTreeMap<u8, Eta>,
    pub recoveries: u32,
    pub command_seq: u32,
    /// (term, epoch) each UAV acknowledged for its assignment.
    pub acked: BTreeMap<u8, (u32, u32)>,
}

pub const SNAPSHOT_FORMAT: &str = "laei-journal/1";

/// Something worth logging or counting.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum SupervisorEvent {
    UavFailed {
        id: u8,
        reason: String,
        /// Seconds since the last state from it.
        silent_s: f64,
    },
    Recovery {
        failed: Vec<u8>,
        operational: Vec<u8>,
        coverage_before: f64,
        coverage_after: f64,
        goals: BTreeMap<u8, Goal>,
    },
    Reassigned {
        swaps: usize,
        cost_before: f64,
        cost_after: f64,
    },
    /// `stalled` had stopped short of its goal beside `parked`, which was on its own: they
    /// swapped goals (`supervisor::stall`).
    StallSwap {
        stalled: u8,
        parked: u8,
    },
    TookOver {
        term: u32,
        silent_s: f64,
        /// What it took over with (its journal at that instant): the epoch, the failed marks
        /// and the goals it mirrored from the supervisor it replaces.
        epoch: u32,
        failed: Vec<u8>,
        goals: BTreeMap<u8, Goal>,
    },
    SteppedDown {
        term: u32,
        by: u8,
    },
    Mirrored {
        term: u32,
        from: u8,
    },
    /// A supervisor message carrying this supervisor's own system id, which it did not send:
    /// someone is impersonating it (or two supervisors share an id). Raised once, then at most
    /// every 10 s while it goes on, with the running count.
    OwnIdHeard {
        msgid: u32,
        count: u64,
    },
    /// A failed UAV the operator returned to the swarm, and the goals everyone flies now.
    Reinstated {
        id: u8,
        goals: BTreeMap<u8, Goal>,
    },
    /// Guidance from the leader that the standby refused to mirror (not finite, outside the
    /// geofence, a goal id or UAV the fleet does not have).
    MirrorRefused {
        from: u8,
        reason: String,
    },
}

/// A message to broadcast, a snapshot to persist, or an event.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Send(MavMessage),
    Journal(Snapshot),
    Event(SupervisorEvent),
}

/// The last state of one UAV as the supervisor knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct UavRecord {
    pub id: u8,
    pub state: Option<LAEI_UAV_STATE_DATA>,
    pub last_heard: Option<Duration>,
    /// Distance to the goal when it was (re)assigned, for progress.
    pub assigned_distance: f64,
    pub(super) last_sent: Option<Duration>,
    /// Its answer to the last mission command: (term, sequence, result).
    pub command_ack: Option<(u32, u32, LaeiAckResult)>,
    /// Its last answer to a goal assignment: (term, epoch, result).
    pub assignment_ack: Option<(u32, u32, LaeiAckResult)>,
    /// Its last answer to an η update: (term, epoch, result).
    pub eta_ack: Option<(u32, u32, LaeiAckResult)>,
    /// The last STATUSTEXT it sent (a refused or abandoned launch says why) and when.
    pub last_text: Option<(Duration, String)>,
}

impl UavRecord {
    /// Where its last state put it, if it has sent one.
    pub fn pos(&self) -> Option<VmasPos> {
        self.state
            .as_ref()
            .map(|s| VmasPos::new(f64::from(s.x), f64::from(s.y)))
    }
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct SupervisorStats {
    pub detections: u64,
    pub recoveries: u64,
    pub reassignments: u64,
    pub takeovers: u64,
    pub step_downs: u64,
    pub assignments_sent: u64,
    pub eta_sent: u64,
    pub acks: u64,
    pub refused_by_uav: u64,
    /// Supervisor messages from a system id not in the fleet file's `[mothership]`.
    pub refused_not_supervisor: u64,
    /// Supervisor messages with this supervisor's own system id (see
    /// [`SupervisorEvent::OwnIdHeard`]).
    pub own_id_heard: u64,
    /// Leader's guidance the standby refused to mirror.
    pub mirror_refused: u64,
}

/// Validation of an operator request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("no UAV {0} in the fleet")]
    NoSuchUav(u8),
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    #[error("goal ({x}, {y}) is outside the geofence {bounds:?}")]
    OutOfGeofence { x: f64, y: f64, bounds: [f64; 4] },
    #[error("this supervisor is in standby; send requests to the active one (term {0})")]
    Standby(u32),
    #[error("UAV {0} is failed")]
    Failed(u8),
    #[error("{0}")]
    Invalid(String),
}

/// Supervisor parameters, from `fleet.toml`.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    pub sysid: u8,
    pub role: Role,
    pub ms: MothershipConfig,
    pub base_eta: Eta,
    pub bounds: [f64; 4],
    pub goal_radius: f64,
    /// UAV ids and their fleet-file goals, in fleet order.
    pub uavs: Vec<(u8, VmasPos)>,
    pub seed: u64,
    /// [`Fleet::mission_hash`], sent in every heartbeat: a bridge of another fleet file is no-go.
    pub fleet_hash: u32,
    /// `[swarm] clock_window_s` in signing-timestamp units.
    pub clock_window: u64,
    /// `[mission] name`, shown by the fleet map.
    pub mission_name: String,
    /// `[mission] uav_radius` (VMAS units), the size of the map's markers.
    pub uav_radius: f64,
    /// The fleet file's obstacles, drawn by the map.
    pub obstacles: Vec<laei_config::Obstacle>,
    /// `[transform]`: the map's scale bar (`scale_m`) and north arrow (`heading_deg`).
    pub frame: laei_transforms::FrameParams,
}

impl SupervisorConfig {
    pub fn from_fleet(fleet: &Fleet, role: Role) -> Self {
        let sysid = match role {
            Role::Primary => fleet.mothership.primary_sysid,
            Role::Backup => fleet.mothership.backup_sysid,
        };
        Self {
            sysid,
            role,
            ms: fleet.mothership.clone(),
            base_eta: fleet.guidance,
            bounds: fleet.mission.bounds,
            goal_radius: fleet.mission.goal_radius,
            uavs: fleet
                .uavs
                .iter()
                .filter_map(|u| u8::try_from(u.id).ok().map(|id| (id, u.goal())))
                .collect(),
            seed: 2024,
            fleet_hash: fleet.mission_hash(),
            clock_window: fleet.swarm.clock_window_units(),
            mission_name: fleet.mission.name.clone(),
            uav_radius: fleet.mission.uav_radius,
            obstacles: fleet.obstacles.clone(),
            frame: fleet.transform,
        }
    }
}

//! `fleet.toml`: the mission, the VMAS ↔ NED transform, the UAVs and their links, the obstacles.
//!
//! Every table denies unknown fields, every number has a default where one makes sense, and
//! [`Fleet::validate`] names the first bad field and its value (NaN included) so a typo never
//! flies. Positions in the file are VMAS units unless a field name says metres (`_m`) or seconds
//! (`_s`). Errors name a UAV by its `id` (`uav[id=3].goal`), never by its place in the file.
//!
//! Two checks need more than the fleet and are left to the caller: [`check_rate_against_dt`]
//! (or [`Fleet::check_rate_against_policy`]) once the model's metadata is loaded, and
//! [`Fleet::check_files`] for the key and token files the fleet names.

use laei_transforms::{FrameParams, Transform, VmasPos};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod checks;
mod validate;

pub use checks::{RATE_DT_TOLERANCE, check_rate_against_dt, relative_to};
pub use validate::{MAX_RATE_HZ, MAX_SECONDS};

/// Why a fleet file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not a fleet (an unknown field, a wrong type). The TOML parser's message is
    /// the source only, so a printed error chain (`{:#}`) says it once.
    #[error("cannot parse {path}")]
    Parse {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("{field} = {value}: {why}")]
    Invalid {
        field: String,
        value: String,
        why: String,
    },
    #[error(transparent)]
    Transform(#[from] laei_transforms::TransformError),
    /// A PX4 connection string that does not parse; the reason is the source.
    #[error("{field}: not a connection string the bridge can open")]
    Link {
        field: String,
        #[source]
        source: laei_link::LinkError,
    },
    /// A file the fleet file names (`[swarm] key_file`, `[mothership] admin_token_file`) that is
    /// missing or cannot be read: [`Fleet::check_files`].
    #[error("{field} = {value:?}: {path} {problem}")]
    File {
        field: String,
        /// As the fleet file writes it.
        value: String,
        /// Resolved against the fleet file's directory.
        path: String,
        /// "does not exist" or "cannot be read".
        problem: &'static str,
        #[source]
        source: std::io::Error,
    },
}

/// A number as an error message shows it: as written for everyday magnitudes (`0.3`, `1000`),
/// with an exponent for huge and tiny ones (`1e308`, not 309 digits).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && (a >= 1e16 || (a != 0.0 && a < 1e-4)) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    why: impl Into<String>,
) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        value: value.to_string(),
        why: why.into(),
    }
}

/// A whole fleet file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fleet {
    #[serde(default)]
    pub mission: Mission,
    #[serde(default)]
    pub transform: FrameParams,
    #[serde(default)]
    pub guidance: Guidance,
    #[serde(default)]
    pub control: Control,
    #[serde(default)]
    pub px4: Px4Link,
    #[serde(default)]
    pub swarm: Swarm,
    #[serde(default)]
    pub policy: PolicyConfig,
    #[serde(default)]
    pub mothership: MothershipConfig,
    #[serde(default, rename = "uav")]
    pub uavs: Vec<Uav>,
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
}

/// `[mission]`: what the swarm is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mission {
    pub name: String,
    /// A UAV within this distance of its goal has reached it (VMAS units).
    pub goal_radius: f64,
    /// UAV body radius for collisions and clearance (VMAS units).
    pub uav_radius: f64,
    /// Geofence `[x_min, y_min, x_max, y_max]` (VMAS units).
    pub bounds: [f64; 4],
    /// Seconds every UAV holds at its goal, once all have arrived, before the fleet lands.
    pub hold_s: f64,
    /// Seconds after take-off after which a UAV lands whatever happened.
    pub timeout_s: f64,
}

impl Default for Mission {
    fn default() -> Self {
        Self {
            name: "laei".into(),
            goal_radius: 0.05,
            uav_radius: 0.05,
            bounds: [-1.5, -1.5, 1.5, 1.5],
            hold_s: 2.0,
            timeout_s: 180.0,
        }
    }
}

/// `[guidance]`: the default η vector, used until (and unless) a supervisor sends another.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Guidance {
    /// Safety margin: minimum centre-to-centre clearance kept from neighbours and obstacle
    /// surfaces (VMAS units).
    pub alpha_safe: f64,
    /// Weight of the Collision Avoidance Vector and repulsion terms.
    pub alpha_avoid: f64,
    /// Speed bound (VMAS units per VMAS second).
    pub v_max: f64,
    /// Seconds without guidance before fallback autonomy.
    pub tau_comm: f64,
    /// Reassignment threshold ε (VMAS units).
    pub tau_reassign: f64,
    /// Recovery priority in [0, 1].
    pub rho_recover: f64,
}

impl Guidance {
    /// The smallest values guidance may take: the swarm link's bounds. A supervisor's η below
    /// these is refused by the bridges, and a fleet file's `[guidance]` by [`Fleet::validate`].
    /// The one copy of these numbers in code (the bridge and the mothership use these).
    pub const MIN: Guidance = Guidance {
        alpha_safe: 0.05,
        alpha_avoid: 0.0,
        v_max: 0.05,
        tau_comm: 0.5,
        tau_reassign: 0.005,
        rho_recover: 0.0,
    };
    /// The largest values guidance may take.
    pub const MAX: Guidance = Guidance {
        alpha_safe: 0.6,
        alpha_avoid: 5.0,
        v_max: 1.0,
        tau_comm: 10.0,
        tau_reassign: 0.5,
        rho_recover: 1.0,
    };
    /// Names in the order of [`Guidance::to_array`].
    pub const NAMES: [&'static str; 6] = [
        "alpha_safe",
        "alpha_avoid",
        "v_max",
        "tau_comm",
        "tau_reassign",
        "rho_recover",
    ];

    /// Every entry finite and within [`Guidance::MIN`] ..= [`Guidance::MAX`], compared at the
    /// f32 precision the swarm link carries η with (0.6 arrives as 0.6000000238…, which is the
    /// bound, not past it); the error names the first that is not.
    pub fn check_bounds(&self) -> Result<(), String> {
        for (i, v) in self.to_array().iter().enumerate() {
            let (lo, hi) = (Self::MIN.to_array()[i], Self::MAX.to_array()[i]);
            let (v32, lo32, hi32) = (*v as f32, lo as f32, hi as f32);
            if !v.is_finite() || v32 < lo32 || v32 > hi32 {
                return Err(format!("{} = {v} is outside [{lo}, {hi}]", Self::NAMES[i]));
            }
        }
        Ok(())
    }

    /// As the 6-vector the policy observes, in the paper's order
    /// `[α_safe, α_avoid, v_max, τ_comm, τ_reassign, ρ_recover]`.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.alpha_safe,
            self.alpha_avoid,
            self.v_max,
            self.tau_comm,
            self.tau_reassign,
            self.rho_recover,
        ]
    }
}

impl Default for Guidance {
    fn default() -> Self {
        Self {
            alpha_safe: 0.15,
            alpha_avoid: 1.0,
            v_max: 0.3,
            tau_comm: 2.0,
            tau_reassign: 0.05,
            rho_recover: 0.0,
        }
    }
}

/// `[control]`: the onboard loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// Control-loop rate (Hz).
    pub rate_hz: f64,
    /// Offboard setpoint stream rate (Hz); PX4 wants > 2, the bridge insists on ≥ 20.
    pub setpoint_rate_hz: f64,
    /// Seconds of setpoints before arming (PX4 wants about 1).
    pub prime_s: f64,
    /// Climb and descent speed while reaching the mission altitude (m/s).
    pub climb_mps: f64,
    /// The loop counts as stalled when its last output is older than this (s); setpoints stop.
    pub stall_s: f64,
    /// Neighbour states older than this are ignored (s).
    pub neighbor_timeout_s: f64,
    /// Deceleration the safety filter counts on when it limits closing speeds (m/s²); keep it
    /// below what the airframe really does (PX4's MPC_ACC_HOR default is 3).
    pub brake_mps2: f64,
    /// Seconds from a new command to the vehicle braking (a control period plus the autopilot's
    /// velocity-loop lag); the safety filter keeps the distance covered meanwhile in reserve.
    pub reaction_s: f64,
    /// Time constant of the autopilot's velocity loop (s): a vehicle closing at `u` covers about
    /// `u` times this before a lower setpoint takes hold, and the safety filter keeps that in
    /// reserve too. PX4: 1 / MPC_XY_VEL_P_ACC (0.55 s at its default 1.8); the mock, fitted to
    /// the real PX4 recordings: 0.6 s. An underestimate lets closing pairs run past `α_safe`.
    pub velocity_lag_s: f64,
    /// Seconds from OFFBOARD to the mission altitude after which the bridge gives up the climb
    /// and lands.
    pub climb_timeout_s: f64,
}

impl Default for Control {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            setpoint_rate_hz: 50.0,
            prime_s: 1.2,
            climb_mps: 1.5,
            stall_s: 0.5,
            neighbor_timeout_s: 3.0,
            brake_mps2: 1.5,
            reaction_s: 0.3,
            velocity_lag_s: 0.6,
            climb_timeout_s: 30.0,
        }
    }
}

/// `[px4]`: the autopilot link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Px4Link {
    /// PX4 counts as lost after this long without a heartbeat (s).
    pub heartbeat_timeout_s: f64,
    /// Seconds to wait for a COMMAND_ACK before resending.
    pub command_timeout_s: f64,
    /// Attempts per command.
    pub command_attempts: u32,
    /// Local position older than this is not valid (s).
    pub position_timeout_s: f64,
    /// Streams PX4 sends that the bridge never reads, by MAVLink message name: each one seen
    /// arriving is turned off on the bridge's own PX4 link (`MAV_CMD_SET_MESSAGE_INTERVAL`, -1)
    /// once per connection. PX4 applies this per link: QGroundControl and other links keep their
    /// streams. `[]` leaves PX4's streams as they are (another program shares the link).
    pub mute_streams: Vec<String>,
    /// PX4's offboard-loss time (s, its `COM_OF_LOSS_T`, default 1.0): once the bridge has sent
    /// no setpoint for about this long with the vehicle armed, PX4 has failed safe and the bridge
    /// yields for the rest of the run, whatever stale frames say.
    pub offboard_loss_s: f64,
    /// ARM requests per launch, each sent only while PX4 reports its pre-arm checks passing;
    /// after that many refusals the launch is abandoned and the bridge is ready again.
    pub arm_attempts: u32,
}

/// PX4's five fastest streams on its onboard link that the bridge never reads: 280 of the ~470
/// messages a second PX4 SITL sends there (`docs/px4-sitl-observed.md`).
pub const DEFAULT_MUTE_STREAMS: [&str; 5] = [
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "HIGHRES_IMU",
    "GLOBAL_POSITION_INT",
    "ODOMETRY",
];

impl Default for Px4Link {
    fn default() -> Self {
        Self {
            heartbeat_timeout_s: 3.0,
            command_timeout_s: 1.0,
            command_attempts: 5,
            position_timeout_s: 0.5,
            mute_streams: DEFAULT_MUTE_STREAMS.iter().map(|s| s.to_string()).collect(),
            offboard_loss_s: 1.0,
            arm_attempts: 3,
        }
    }
}

/// `[swarm]`: the state exchange between bridges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Swarm {
    /// Where every bridge sends its state (`HOST:PORT`); a relay, a supervisor or a broadcast
    /// address. Bridges also accept state from anyone on their own swarm port.
    pub endpoints: Vec<String>,
    /// File with the MAVLink 2 signing key (64 hex digits), relative to the fleet file. Empty:
    /// the swarm link is unsigned. With a key every bridge and supervisor signs what it sends
    /// and refuses anything unsigned, forged or replayed (`docs/swarm-link.md`).
    pub key_file: String,
    /// How far apart the hosts' clocks may be on a signed link (s): a frame stamped further ahead
    /// of the local clock is refused (and its timestamp never adopted), and a stream first heard
    /// further behind the newest timestamp is refused. Keep the hosts within it (GPS time, chrony).
    pub clock_window_s: f64,
    /// Fly with an unsigned swarm link (no `key_file`). Off by default: `laei bridge` and
    /// `laei mothership` refuse to start unsigned unless the fleet file says so, since on an
    /// unsigned link anyone who can send to the swarm port can lead the swarm. For a lab.
    pub allow_unsigned: bool,
}

impl Default for Swarm {
    fn default() -> Self {
        Self {
            endpoints: Vec::new(),
            key_file: String::new(),
            clock_window_s: 10.0,
            allow_unsigned: false,
        }
    }
}

impl Swarm {
    /// [`Swarm::clock_window_s`] in signing-timestamp units (10 µs).
    pub fn clock_window_units(&self) -> u64 {
        (self.clock_window_s.max(0.0) * 100_000.0) as u64
    }
}

/// `[mothership]`: the supervisors (`laei mothership`), their timing and failure detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MothershipConfig {
    /// MAVLink system id of the primary on the swarm link.
    pub primary_sysid: u8,
    /// MAVLink system id of the backup.
    pub backup_sysid: u8,
    /// Supervisor heartbeat rate.
    pub heartbeat_hz: f64,
    /// A UAV whose state has not arrived for this long is failed.
    pub state_timeout_s: f64,
    /// A UAV reporting less battery than this (%) is failed.
    pub critical_battery_pct: f64,
    /// The backup takes over when no active supervisor has been heard for this long.
    pub takeover_s: f64,
    /// Period of the pairwise-exchange refinement and the η rules (the threshold ε is
    /// `guidance.tau_reassign`).
    pub reassign_period_s: f64,
    /// Unacknowledged guidance is sent again after this long; all guidance is repeated at this
    /// period anyway so that a UAV that missed it catches up.
    pub resend_s: f64,
    /// Sensing radius of the coverage metric used by recovery (VMAS units).
    pub coverage_r: f64,
    /// Where the primary's admin API listens (HTTP + JSON). Off loopback it requires
    /// `admin_token_file`.
    pub admin: String,
    /// Where the backup's admin API listens; `laei fleet` asks both and follows the leader.
    pub backup_admin: String,
    /// File holding the admin API's bearer token, relative to the fleet file.
    pub admin_token_file: String,
}

impl Default for MothershipConfig {
    fn default() -> Self {
        Self {
            primary_sysid: 250,
            backup_sysid: 251,
            heartbeat_hz: 5.0,
            state_timeout_s: 1.0,
            critical_battery_pct: 15.0,
            takeover_s: 1.5,
            reassign_period_s: 1.0,
            resend_s: 1.0,
            coverage_r: 0.3,
            admin: "127.0.0.1:8750".into(),
            backup_admin: "127.0.0.1:8751".into(),
            admin_token_file: String::new(),
        }
    }
}

/// Which controller flies the mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The learned ONNX policy (`docs/policy-interface.md`).
    #[default]
    Policy,
    /// The deterministic controller (A* path, Collision Avoidance Vector, repulsion).
    Fallback,
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    /// `policy` or `fallback`, as the fleet file and `--controller` write it.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "policy" => Ok(ControllerKind::Policy),
            "fallback" => Ok(ControllerKind::Fallback),
            other => Err(format!("{other:?}: expected policy or fallback")),
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ControllerKind::Policy => "policy",
            ControllerKind::Fallback => "fallback",
        })
    }
}

/// `[policy]`: the onboard controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    pub controller: ControllerKind,
    /// The model directory (`policy.onnx` and `metadata.json`), relative to the fleet file.
    pub model: String,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Policy,
            model: "models/laei".into(),
        }
    }
}

/// One `[[uav]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uav {
    /// Fleet-wide id, 1-based.
    pub id: u32,
    /// PX4's MAVLink system id (defaults to `id`).
    #[serde(default)]
    pub sysid: Option<u8>,
    /// The PX4 link of this UAV's bridge.
    pub px4: String,
    /// Where this UAV's bridge receives swarm state (`HOST:PORT`, port 0 for any).
    #[serde(default = "default_swarm_bind")]
    pub swarm: String,
    /// Where the UAV boots (its PX4 local origin), VMAS.
    pub start: [f64; 2],
    /// Its goal, VMAS.
    pub goal: [f64; 2],
}

fn default_swarm_bind() -> String {
    "0.0.0.0:0".into()
}

impl Uav {
    pub fn sysid(&self) -> u8 {
        self.sysid.unwrap_or(self.id as u8)
    }
    pub fn start(&self) -> VmasPos {
        VmasPos::new(self.start[0], self.start[1])
    }
    pub fn goal(&self) -> VmasPos {
        VmasPos::new(self.goal[0], self.goal[1])
    }
}

/// One `[[obstacle]]`: a vertical cylinder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub center: [f64; 2],
    pub radius: f64,
}

impl Obstacle {
    pub fn center(&self) -> VmasPos {
        VmasPos::new(self.center[0], self.center[1])
    }
}

impl Fleet {
    /// Reads and validates a fleet file.
    pub fn load(path: &Path) -> Result<Fleet, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates fleet TOML; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Fleet, ConfigError> {
        let fleet: Fleet = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: origin.to_string(),
            source,
        })?;
        fleet.validate()?;
        Ok(fleet)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// A hash of what every process of one swarm must agree on: the mission, the frames, η and
    /// the tuning, the UAVs' ids, starts and goals, the obstacles and the supervisors' ids. It
    /// leaves out what is local wiring (PX4 links, swarm addresses, key and token paths, the
    /// admin address, the model directory), so every companion computer and mothership of one
    /// fleet gets the same value from its own copy. Never 0 (0 on the wire means "not sent").
    pub fn mission_hash(&self) -> u32 {
        use sha2::Digest;
        let mut f = self.clone();
        f.swarm = Swarm::default();
        f.policy.model = String::new();
        f.mothership.admin = String::new();
        f.mothership.backup_admin = String::new();
        f.mothership.admin_token_file = String::new();
        for u in &mut f.uavs {
            u.px4 = String::new();
            u.swarm = String::new();
        }
        let d = sha2::Sha256::digest(f.to_toml().as_bytes());
        let h = u32::from_be_bytes([d[0], d[1], d[2], d[3]]);
        h.max(1)
    }

    /// The UAV with fleet id `id`, and its index.
    pub fn uav(&self, id: u32) -> Option<(usize, &Uav)> {
        self.uavs.iter().enumerate().find(|(_, u)| u.id == id)
    }

    /// The VMAS ↔ local-NED transform of the UAV at `index`: its local origin is its start.
    pub fn transform_for(&self, index: usize) -> Result<Transform, ConfigError> {
        let uav = self
            .uavs
            .get(index)
            .ok_or_else(|| invalid("uav", index, "no such index"))?;
        Ok(Transform::for_vehicle(&self.transform, index, uav.start())?)
    }
}

#[cfg(test)]
mod tests;

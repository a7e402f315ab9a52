//! `laei-mock-px4`: a stand-in for PX4 SITL that flies N multicopters in one process, for CI and
//! for the researcher's first flights (policy → `mock_px4` → PX4 SITL → hardware).
//!
//! Layers:
//! * [`vehicle`]: one PX4, sans-IO (time is an input): commander, offboard checks, failsafe, land
//!   detector, streams, point-mass dynamics.
//! * [`world`]: every vehicle in one world NED frame with the fleet's obstacles, and the ground
//!   truth (collisions once per onset, minimum separation and clearance, trajectories).
//! * [`shell`]: tokio: two UDP sockets per vehicle like SITL instance i (the onboard link,
//!   14580 + i → 14540 + i, and the GCS link, 18570 + i → 14550 and every peer that talks to
//!   it), the physics timer on the real clock,
//!   fault injection (kill, cut, loss, latency), `.tlog` recording, a JSON control socket
//!   (requests in the `control` module docs).
//!
//! # Reproduced (`docs/px4-sitl-observed.md` lists each behaviour with the recording it is from)
//! * HEARTBEAT: QUADROTOR, PX4, mavlink_version 3; boots disarmed in AUTO.LOITER (custom_mode
//!   0x03040000, base_mode 0x1d); UNINIT until the pre-arm checks pass (2 s), then STANDBY while
//!   it can arm in its mode (UNINIT again disarmed in OFFBOARD without setpoints); armed OFFBOARD
//!   0x91, armed AUTO 0x9d, Position 0x51 / 0xd1, ACTIVE; CRITICAL during a failsafe; disarming
//!   returns to the last user mode that allows arming (after NAV_LAND: OFFBOARD).
//! * Streams from boot, without waiting for a client, at PX4's rates: HEARTBEAT 1, ATTITUDE 100,
//!   GLOBAL_POSITION_INT 50, LOCAL_POSITION_NED 30, TIMESYNC (requests: tc1 0, ts1 boot ns) 10,
//!   ALTITUDE 10, EXTENDED_SYS_STATE 5, SYS_STATUS 5 (sensor bits as at boot, after 1 s and
//!   after 3 s; PREARM_CHECK health = can arm in the current mode; battery -1 A),
//!   BATTERY_STATUS 0.5, HOME_POSITION 0.5 Hz; SET_MESSAGE_INTERVAL and REQUEST_MESSAGE for these.
//! * STATUSTEXT only while a GCS heartbeat (MAV_TYPE_GCS) was heard on the link in the last
//!   1.5 s: the bridge (an onboard controller) gets none.
//! * Commands (COMMAND_LONG and COMMAND_INT): for this sysid or 0 only; ACKs addressed to the
//!   sender; ARM (TEMPORARILY_REJECTED + "Arming denied: Resolve system health failures first"
//!   before the pre-arm checks pass or where it cannot arm: OFFBOARD without a setpoint stream,
//!   Position without manual control; "Armed by external command"), disarm (landed, or forced
//!   with 21196), DO_SET_MODE (every accepted one acked twice; OFFBOARD accepted disarmed without
//!   setpoints, TEMPORARILY_REJECTED armed without them; a manual mode without MANUAL_CONTROL
//!   ACCEPTED then TEMPORARILY_REJECTED + "Switching to Position is currently not available"),
//!   NAV_TAKEOFF, NAV_LAND ("Landing at current position"), NAV_RETURN_TO_LAUNCH,
//!   REQUEST_MESSAGE (the streams and AUTOPILOT_VERSION: PX4's capability bits, v1.17 dev),
//!   REQUEST_AUTOPILOT_CAPABILITIES, anything else UNSUPPORTED.
//! * Offboard: SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED or BODY_NED; all-ignored masks rejected;
//!   position, velocity, acceleration per axis; "present" while the last setpoint is under
//!   COM_OF_LOSS_T = 1 s old (PX4's offboardCheck; so MAVSDK's arm, one setpoint, OFFBOARD flies),
//!   lost after that → "Failsafe activated" (severity 2), AUTO.RTL (Position with manual
//!   control), CRITICAL; setpoints that arrive again put it back in OFFBOARD by itself (a user's
//!   RTL or LAND stays).
//! * Manual control: MANUAL_CONTROL (a GCS's virtual joystick), lost after COM_RC_LOSS_T 0.5 s;
//!   Position mode flies the sticks and holds when centred (the other manual modes are flown as
//!   Position); manual control lost there → RTL, back when it returns.
//! * The GCS link (`docs/px4-sitl-observed.md` § 10): PX4 SITL's rates there (HEARTBEAT 1,
//!   ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT 50, SYS_STATUS, EXTENDED_SYS_STATE,
//!   ALTITUDE 1, BATTERY_STATUS, HOME_POSITION 0.5 Hz), the same commands as the onboard link;
//!   per link: the streams, SET_MESSAGE_INTERVAL, whether a GCS is connected (STATUSTEXT).
//! * Parameters (both links): PARAM_REQUEST_LIST (`_HASH_CHECK` first, then every parameter in
//!   name order), PARAM_REQUEST_READ by name and index, PARAM_SET (PX4's "[pm]" texts for an
//!   unknown name or a wrong type), INT32 bytewise; PX4's defaults for the commander,
//!   multicopter position control, land detector and MAVLink parameters, the ones that drive the
//!   model live (`vehicle::ParamTable::px4_defaults`).
//! * Missions: none; MISSION_REQUEST_LIST → MISSION_COUNT 0, MISSION_CLEAR_ALL → ACCEPTED, other
//!   transfers an error MISSION_ACK at once (no ground-station timeouts).
//! * Flight fitted to PX4 SITL (SIH): velocity loop τ 0.6 s horizontal / 0.3 s vertical after a
//!   0.1 s delay, settling at 0.875 / 0.8 of an offboard velocity setpoint, 4 m/s²; spool-up
//!   (1 s) and PX4's take-off ramp (3 s, from below hover to MPC_TKO_SPEED 1.5 m/s); RTL (climb to
//!   5 m above home if lower, return, land); LAND at 0.65 m/s, 0.3 m/s over the last 0.6 m, with
//!   landed_state LANDING; "Takeoff detected" above 0.5 m, "Landing detected" 3.3 s after ground
//!   contact, disarm 2 s later, or 10 s after arming without taking off; the EKF's ground offset
//!   (reported z wanders over 0…0.65 m on the ground).
//!
//! # Not reproduced
//! * The many other PX4 messages (HIGHRES_IMU, ODOMETRY, VFR_HUD, GPS_RAW_INT, EVENT,
//!   CURRENT_MODE, VFR_HUD, …), PX4's self-addressed gimbal commands, mission uploads, FTP,
//!   PARAM_EXT, most of PX4's ~1000 parameters, MAVLink
//!   signing, RC, Altitude/Manual/Stabilized/Acro as modes of their own, battery failsafes,
//!   geofence, yaw (heading stays 0; BODY_NED is therefore LOCAL_NED), the EKF's constant offset
//!   (PX4 SITL read −0.56 m on the ground; the mock's ground truth is `down = 0`), sensor noise
//!   (optional, off by default), wind, lockstep timing; the faults (cut, loss, latency) and the
//!   tlogs cover the onboard link only (the GCS link goes silent only with a killed vehicle).

mod control;
pub mod shell;
pub mod vehicle;
pub mod world;

pub use shell::{Faults, MockOptions, Ready, ReadyVehicle, run, run_until};
pub use vehicle::{Vehicle, VehicleParams};
pub use world::{
    FinalState, ObstacleM, Totals, TrajSample, VehicleReport, World, WorldConfig, WorldReport,
};

/// Why the mock could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum MockError {
    #[error("{what}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Config(#[from] laei_config::ConfigError),
    #[error(transparent)]
    Transform(#[from] laei_transforms::TransformError),
    #[error(transparent)]
    Link(#[from] laei_link::LinkError),
    #[error("bad mock option: {0}")]
    Invalid(String),
}

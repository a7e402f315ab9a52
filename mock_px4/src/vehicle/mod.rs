//! One PX4 multicopter, sans-IO: its commander (modes, arming, offboard checks, failsafe, land
//! detector) and a point-mass model of its position controller and airframe.
//!
//! Time is always an input: [`Vehicle::handle`] takes what arrived, [`Vehicle::step`] advances the
//! physics and the state machines, [`Vehicle::streams`] says what is due on the onboard link.
//!
//! Frame: the vehicle's PX4 local NED frame, origin where it booted, ground at `down = 0`. The
//! reported LOCAL_POSITION_NED z carries the EKF's wandering ground offset (0…0.65 m, as the bridge
//! recordings show); PX4 SITL's constant −0.56 m of `px4-sitl-sih-offboard.tlog` is not copied.

mod commander;
mod dynamics;
mod failsafe;
mod flight;
mod health;
mod links;
mod mission;
mod params;
mod streams;
#[cfg(test)]
mod tests;

use dynamics::Kinematics;
use laei_link::px4::Px4Mode;
use laei_transforms::{NedPos, NedVel};
use mavlink::dialects::common::{MavLandedState, MavModeFlag, MavSeverity, MavState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::time::Duration;

pub use links::Link;
pub use params::{ParamKind, ParamTable, ParamValue};
pub use streams::{DEFAULT_STREAMS, GCS_STREAMS, stream_ids};

/// PX4 parameters and the model's constants. Defaults are PX4's defaults (parameter names given)
/// or fitted to the SITL recordings (`docs/px4-sitl-observed.md` § 7 gives each fit).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// Geodetic position of the local origin (where the vehicle booted).
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    /// AMSL altitude of the local origin, metres.
    pub origin_alt_m: f64,
    /// ATTITUDE stream rate (PX4 onboard link: 100 Hz).
    pub attitude_hz: f64,
    /// PX4's pre-arm checks (sensors, estimator) pass this long after boot (s): until then the
    /// heartbeat reads UNINIT and ARM is TEMPORARILY_REJECTED. The bridge recordings: UNINIT at
    /// 1.0 s, STANDBY at 2.0 s after the first heartbeat. 0 = ready at boot.
    pub prearm_s: f64,
    /// The first health report (SYS_STATUS sensors present) comes this long after boot (s).
    pub sensors_s: f64,
    /// `COM_OF_LOSS_T`: offboard signal lost after this long without a setpoint (s).
    pub of_loss_t_s: f64,
    /// With `offboard_prime_s` > 0: setpoints must arrive faster than this to count as a
    /// stream (Hz)...
    pub offboard_min_rate_hz: f64,
    /// ...and have done so for this long before OFFBOARD may be entered armed or armed into (s).
    /// PX4 asks for none of this (its `offboardCheck`: one setpoint within `COM_OF_LOSS_T`; PX4's
    /// docs advise a stream for ~1 s), so 0: MAVSDK's flow (arm, one setpoint, OFFBOARD at once)
    /// is accepted as PX4 accepts it.
    pub offboard_prime_s: f64,
    /// `COM_DISARM_LAND`: disarm this long after landing (s).
    pub disarm_land_s: f64,
    /// `COM_DISARM_PRELAND`: disarm when armed this long on the ground without taking off (s).
    pub disarm_preland_s: f64,
    /// `MPC_SPOOLUP_TIME`: no motion this long after arming (s).
    pub spoolup_s: f64,
    /// `MPC_TKO_RAMP_T`: the upward speed limit ramps from `takeoff_ramp_init` to
    /// `takeoff_speed` over this long at take-off (s).
    pub takeoff_ramp_s: f64,
    /// Where the take-off ramp starts (m/s up; negative: thrust below hover). PX4 starts it at
    /// −g / `MPC_Z_VEL_P_ACC` = −2.45; SIH lifts off as if from −1.0 (fit, three recordings).
    pub takeoff_ramp_init: f64,
    /// `MIS_TAKEOFF_ALT` (m above the take-off point).
    pub takeoff_alt_m: f64,
    /// `MPC_TKO_SPEED` (m/s).
    pub takeoff_speed: f64,
    /// `RTL_RETURN_ALT`: RTL climbs to at least this height above home first (m).
    pub rtl_alt_m: f64,
    /// RTL horizontal speed (`MPC_XY_CRUISE`, m/s).
    pub rtl_speed: f64,
    /// Descent speed of AUTO.LAND below `land_alt2_m` (m/s): `MPC_LAND_SPEED` is 0.7, SIH flies
    /// 0.64–0.68 (three recordings).
    pub land_speed: f64,
    /// `MPC_LAND_ALT1`, `MPC_LAND_ALT2` (m): above ALT1 LAND descends at `vel_down_max`, blended
    /// down to `land_speed` at ALT2.
    pub land_alt1_m: f64,
    pub land_alt2_m: f64,
    /// `MPC_LAND_CRWL` (m/s), flown over the last `land_crawl_alt_m` (PX4: `MPC_LAND_ALT3` 1 m
    /// by its distance sensor; the crawl began 0.55–0.62 m above the touchdown).
    pub land_crawl_speed: f64,
    pub land_crawl_alt_m: f64,
    /// The land detector says ON_GROUND this long after ground contact (s): 3.35–3.37 s in the
    /// bridge's mission and stall recordings (`LNDMC_TRIG_TIME` stages while the thrust winds
    /// down).
    pub land_detect_s: f64,
    /// Landed → in air above this height (m).
    pub takeoff_detect_alt_m: f64,
    /// Acceleration limits, m/s²: horizontal fitted (4.0), vertical `MPC_ACC_DOWN_MAX`-like.
    pub acc_xy: f64,
    pub acc_z: f64,
    /// `MPC_XY_VEL_MAX`, `MPC_Z_VEL_MAX_UP`, `MPC_Z_VEL_MAX_DN` (m/s).
    pub vel_xy_max: f64,
    pub vel_up_max: f64,
    pub vel_down_max: f64,
    /// Position P gain (1/s; `MPC_XY_P` 0.95, `MPC_Z_P` 1.0).
    pub pos_gain: f64,
    /// Velocity-loop time constants (s): horizontal 0.6, vertical 0.3 (fit).
    pub vel_tau_xy: f64,
    pub vel_tau_z: f64,
    /// The fraction of an offboard velocity setpoint the vehicle settles at: horizontal 0.875,
    /// vertical 0.8 (fit: PX4's velocity P loop against SIH's drag; the integrators do not catch
    /// up within the recordings' steps).
    pub offboard_gain_xy: f64,
    pub offboard_gain_z: f64,
    /// Offboard setpoints act this long after they arrive (s; fit 0.1).
    pub offboard_delay_s: f64,
    /// The EKF's ground offset: reported z on the ground wanders between 0 and this (m; the
    /// bridge recordings: +0.01…+0.63), at `ground_z_drift_rate` (m/s). 0 = none.
    pub ground_z_drift_m: f64,
    pub ground_z_drift_rate: f64,
    /// Battery drain while armed, fraction of capacity per second.
    pub battery_drain_per_s: f64,
    /// Standard deviation of the (uniform, seeded) noise on reported positions, m; 0 = none.
    pub noise_m: f64,
    pub seed: u64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            origin_lat_deg: 47.397745,
            origin_lon_deg: 8.545593,
            origin_alt_m: 488.0,
            attitude_hz: 100.0,
            prearm_s: 2.0,
            sensors_s: 1.0,
            of_loss_t_s: 1.0,
            offboard_min_rate_hz: 2.0,
            offboard_prime_s: 0.0,
            disarm_land_s: 2.0,
            disarm_preland_s: 10.0,
            spoolup_s: 1.0,
            takeoff_ramp_s: 3.0,
            takeoff_ramp_init: -1.0,
            takeoff_alt_m: 2.5,
            takeoff_speed: 1.5,
            rtl_alt_m: 5.0,
            rtl_speed: 5.0,
            land_speed: 0.65,
            land_alt1_m: 10.0,
            land_alt2_m: 5.0,
            land_crawl_speed: 0.3,
            land_crawl_alt_m: 0.6,
            land_detect_s: 3.3,
            takeoff_detect_alt_m: 0.5,
            acc_xy: 4.0,
            acc_z: 3.0,
            vel_xy_max: 12.0,
            vel_up_max: 3.0,
            vel_down_max: 1.5,
            pos_gain: 1.0,
            vel_tau_xy: 0.6,
            vel_tau_z: 0.3,
            offboard_gain_xy: 0.875,
            offboard_gain_z: 0.8,
            offboard_delay_s: 0.1,
            ground_z_drift_m: 0.65,
            ground_z_drift_rate: 0.05,
            battery_drain_per_s: 0.001,
            noise_m: 0.0,
            seed: 0,
        }
    }
}

/// What the vehicle is doing inside its current mode.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Task {
    /// Holding `hold` (or idle on the ground when `None`).
    Hold(Option<NedPos>),
    Takeoff(Option<NedPos>),
    /// Descending at (north, east).
    Land(f64, f64),
    RtlClimb {
        north: f64,
        east: f64,
        down: f64,
    },
    RtlReturn {
        down: f64,
    },
    /// Following the offboard setpoint.
    Offboard,
    /// Position mode: the sticks ask for velocity; centred, it holds where it stopped.
    Posctl(Option<NedPos>),
}

/// The last accepted offboard setpoint: per axis (north, east, down), what is not ignored.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Setpoint {
    pub pos: [Option<f64>; 3],
    pub vel: [Option<f64>; 3],
    pub acc: [Option<f64>; 3],
}

/// One simulated PX4 vehicle.
#[derive(Debug, Clone)]
pub struct Vehicle {
    sysid: u8,
    compid: u8,
    p: VehicleParams,
    k: Kinematics,
    mode: Px4Mode,
    /// Where PX4 goes when it disarms: the last mode the user chose that allows arming
    /// (`UserModeIntention`'s nav state after disarming).
    mode_after_disarm: Px4Mode,
    task: Task,
    armed: bool,
    armed_at: Duration,
    took_off: bool,
    landed: MavLandedState,
    /// While a failsafe holds: the user's mode it gives back when its condition clears.
    failsafe: Option<Px4Mode>,
    /// The last MANUAL_CONTROL (x, y, z, r) and when it came.
    manual: Option<(Duration, [i16; 4])>,
    home: NedPos,
    takeoff_alt: f64,
    /// When landing was detected (the disarm timer runs from here).
    touchdown_at: Option<Duration>,
    /// Since when the vehicle touches the ground (the land detector's timer).
    contact_since: Option<Duration>,
    ramp_start: Option<Duration>,
    sp: Option<Setpoint>,
    /// Setpoints by arrival, for the reaction delay.
    sp_queue: VecDeque<(Duration, Setpoint)>,
    sp_last: Option<Duration>,
    sp_stream_start: Option<Duration>,
    sp_accepted: u64,
    sp_rejected: u64,
    battery: f64,
    /// Per link: streams, queued STATUSTEXTs, whether a GCS is there.
    links: [links::LinkState; 2],
    /// The link the message being handled came in on.
    asking: Link,
    /// PX4's parameters (some of them drive `p`).
    params: ParamTable,
    text_id: u16,
    rng: ChaCha8Rng,
    /// The EKF's ground offset (m, reported z minus true z), its rate and where it is heading.
    z_drift: f64,
    z_drift_rate: f64,
    z_drift_target: f64,
    drift_rng: ChaCha8Rng,
}

impl Vehicle {
    /// A vehicle booted at its local origin, on the ground, disarmed, in AUTO.LOITER.
    pub fn new(sysid: u8, params: VehicleParams) -> Self {
        let mut drift_rng = ChaCha8Rng::seed_from_u64(params.seed ^ u64::from(sysid) ^ 0x5eed_d81f);
        let max = params.ground_z_drift_m.max(0.0);
        let z_drift = drift_rng.gen_range(0.0..=max / 2.0);
        let z_drift_target = drift_rng.gen_range(0.0..=max);
        Self {
            sysid,
            compid: 1,
            links: [
                links::LinkState::onboard(params.attitude_hz),
                links::LinkState::gcs(),
            ],
            asking: Link::Onboard,
            params: ParamTable::px4_defaults(sysid, &params),
            rng: ChaCha8Rng::seed_from_u64(params.seed ^ u64::from(sysid)),
            takeoff_alt: params.takeoff_alt_m,
            p: params,
            k: Kinematics::default(),
            mode: Px4Mode::LOITER,
            mode_after_disarm: Px4Mode::LOITER,
            task: Task::Hold(None),
            armed: false,
            armed_at: Duration::ZERO,
            took_off: false,
            landed: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            failsafe: None,
            manual: None,
            home: NedPos::default(),
            touchdown_at: None,
            contact_since: None,
            ramp_start: None,
            sp: None,
            sp_queue: VecDeque::new(),
            sp_last: None,
            sp_stream_start: None,
            sp_accepted: 0,
            sp_rejected: 0,
            battery: 1.0,
            text_id: 0,
            z_drift,
            z_drift_rate: 0.0,
            z_drift_target,
            drift_rng,
        }
    }

    pub fn sysid(&self) -> u8 {
        self.sysid
    }
    pub fn compid(&self) -> u8 {
        self.compid
    }
    pub fn params(&self) -> &VehicleParams {
        &self.p
    }
    /// PX4's parameter table as a GCS reads it.
    pub fn param_table(&self) -> &ParamTable {
        &self.params
    }
    /// True local NED position (no noise).
    pub fn position(&self) -> NedPos {
        self.k.pos
    }
    pub fn velocity(&self) -> NedVel {
        self.k.vel
    }
    pub fn mode(&self) -> Px4Mode {
        self.mode
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn landed_state(&self) -> MavLandedState {
        self.landed
    }
    /// Whether an offboard-loss failsafe is active (cleared by a mode change, disarming, or
    /// setpoints arriving again, which return the vehicle to OFFBOARD).
    pub fn in_failsafe(&self) -> bool {
        self.failsafe.is_some()
    }
    pub fn home(&self) -> NedPos {
        self.home
    }
    /// Battery remaining, 0..1.
    pub fn battery(&self) -> f64 {
        self.battery
    }
    /// Offboard setpoints accepted and rejected so far.
    pub fn setpoint_counts(&self) -> (u64, u64) {
        (self.sp_accepted, self.sp_rejected)
    }

    /// Disarmed: STANDBY when it could arm in its mode, else UNINIT (at boot, or disarmed in
    /// OFFBOARD without setpoints); armed: ACTIVE, CRITICAL during a failsafe.
    pub fn system_status(&self, now: Duration) -> MavState {
        if !self.armed {
            if self.can_arm_in(self.mode, now) {
                MavState::MAV_STATE_STANDBY
            } else {
                MavState::MAV_STATE_UNINIT
            }
        } else if self.failsafe.is_some() {
            MavState::MAV_STATE_CRITICAL
        } else {
            MavState::MAV_STATE_ACTIVE
        }
    }

    /// HEARTBEAT `base_mode`: CUSTOM_MODE_ENABLED | STABILIZE always, AUTO | GUIDED in AUTO modes,
    /// SAFETY_ARMED when armed. So AUTO: 0x1d / 0x9d, OFFBOARD: 0x11 / 0x91 (0x11 is not in the
    /// recording, no heartbeat fell in that window; it is 0x91 without the armed bit).
    pub fn base_mode(&self) -> MavModeFlag {
        let mut m = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        if self.mode.main == laei_link::px4::main_mode::AUTO {
            m |=
                MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        if failsafe::is_manual(self.mode) {
            // POSCTL: 0x51 disarmed, 0xd1 armed (bridge-pilot-takeover-real-px4.tlog).
            m |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        }
        if self.armed {
            m |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        m
    }

    /// PX4's offboard signal: a setpoint within `COM_OF_LOSS_T`; with `offboard_prime_s` > 0 also
    /// a stream above `offboard_min_rate_hz` for that long.
    pub fn offboard_signal_present(&self, now: Duration) -> bool {
        if self.offboard_signal_lost(now) {
            return false;
        }
        if self.p.offboard_prime_s <= 0.0 {
            return true;
        }
        match (self.sp_last, self.sp_stream_start) {
            (Some(last), Some(start)) => {
                now.saturating_sub(last).as_secs_f64() <= self.max_gap()
                    && now.saturating_sub(start).as_secs_f64() >= self.p.offboard_prime_s
            }
            _ => false,
        }
    }

    /// No setpoint for `COM_OF_LOSS_T`.
    pub fn offboard_signal_lost(&self, now: Duration) -> bool {
        self.sp_last
            .is_none_or(|t| now.saturating_sub(t).as_secs_f64() > self.p.of_loss_t_s)
    }

    fn max_gap(&self) -> f64 {
        1.0 / self.p.offboard_min_rate_hz.max(1e-3)
    }

    fn altitude_above_ground(&self) -> f64 {
        -self.k.pos.down
    }

    /// Queues a STATUSTEXT for every link's next [`Vehicle::streams_on`].
    fn announce(&mut self, severity: MavSeverity, text: &str) {
        let msgs = self.statustext(severity, text);
        for l in &mut self.links {
            l.queue(&msgs);
        }
    }

    pub(crate) fn arm(&mut self, now: Duration) {
        self.armed = true;
        self.armed_at = now;
        self.took_off = false;
        self.touchdown_at = None;
        self.contact_since = None;
        self.ramp_start = None;
        self.failsafe = None;
        // PX4 resets home when it arms.
        self.home = self.k.pos;
        self.task = match self.task {
            Task::Takeoff(_) => Task::Takeoff(None),
            Task::Hold(_) => Task::Hold(None),
            t => t,
        };
    }

    /// Disarms; the mode goes back to the last one the user chose that allows arming (after a
    /// LAND, RTL or the failsafe's RTL, e.g. OFFBOARD: `bridge-mission-real-px4.tlog` reads
    /// OFFBOARD, UNINIT once the landed vehicle disarmed).
    pub(crate) fn disarm(&mut self) {
        self.armed = false;
        self.failsafe = None;
        self.ramp_start = None;
        self.touchdown_at = None;
        if self.mode != self.mode_after_disarm {
            self.set_mode(self.mode_after_disarm);
        }
    }

    /// Switches mode and sets up what the mode does from here.
    pub(crate) fn set_mode(&mut self, mode: Px4Mode) {
        use laei_link::px4::auto_sub;
        let in_air = self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        let pos = self.k.pos;
        self.mode = mode;
        self.task = if mode.is_offboard() {
            Task::Offboard
        } else if failsafe::is_manual(mode) {
            Task::Posctl(None)
        } else {
            match mode.sub {
                auto_sub::TAKEOFF => Task::Takeoff(None),
                auto_sub::LAND => Task::Land(pos.north, pos.east),
                auto_sub::RTL => self.rtl_start(),
                _ => Task::Hold(in_air.then_some(pos)),
            }
        };
    }

    fn rtl_start(&mut self) -> Task {
        let pos = self.k.pos;
        if self.landed == MavLandedState::MAV_LANDED_STATE_ON_GROUND {
            return Task::Land(pos.north, pos.east);
        }
        let rtl_down = self.home.down - self.p.rtl_alt_m;
        let down = pos.down.min(rtl_down);
        let above = self.home.down - down;
        let amsl = self.p.origin_alt_m - down;
        self.announce(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("RTL: start return at {amsl:.0} m ({above:.0} m above destination)"),
        );
        if pos.down > rtl_down + 0.3 {
            Task::RtlClimb {
                north: pos.north,
                east: pos.east,
                down,
            }
        } else {
            Task::RtlReturn { down }
        }
    }

    /// Freezes the vehicle where it is (a killed vehicle hovering in place).
    pub(crate) fn freeze(&mut self) {
        self.k.vel = NedVel::ZERO;
        self.k.acc = NedVel::ZERO;
    }
}

//! PX4's health and arming checks as they show on the wire: the pre-arm checks that pass a while
//! after boot, "can arm in this mode" (HEARTBEAT `system_status`, ARM), and the SYS_STATUS sensor
//! and health bits, including MAV_SYS_STATUS_PREARM_CHECK.
//!
//! PX4 computes `can_arm` per navigation state (`HealthAndArmingChecks`); the heartbeat reads
//! STANDBY while it can arm in the current mode and UNINIT while it cannot (at boot, and after a
//! landing that left it disarmed in OFFBOARD without setpoints: `bridge-mission-real-px4.tlog`
//! ends that way). SYS_STATUS shows the health report, which PX4 publishes at most every 2 s
//! (`Report`'s minimum reporting interval): in all three bridge recordings the first report comes
//! ~1 s after the first heartbeat and the one with the checks passed 2 s later (3.0 s), although
//! the heartbeat read STANDBY at 2.0 s and an ARM at 2.2 s was accepted. After boot the bit
//! follows the checks at once while disarmed (`px4-sitl-sih-offboard.tlog`: cleared 26 ms after
//! OFFBOARD without setpoints, set again after LOITER) and stays set while armed (it did through
//! the failsafe and the landing in `bridge-stall-real-px4.tlog`).

use super::Vehicle;
use laei_link::px4::{Px4Mode, auto_sub, main_mode};
use std::time::Duration;

/// SYS_STATUS bits once the sensors are up: GYRO, ACCEL, MAG, ABS_PRESSURE, GPS,
/// XY_POSITION_CONTROL, LOGGING, BATTERY present; RC_RECEIVER enabled too.
const PRESENT: u32 = 0x0300_402f;
const ENABLED: u32 = 0x0301_402f;
/// Health with every check passed, without PREARM_CHECK.
const HEALTHY: u32 = 0x0320_c83f;
/// Health while the estimator settles: no XY_POSITION_CONTROL (local position estimate).
const SETTLING: u32 = 0x0320_883f;
/// The values of the first SYS_STATUS after boot, before the first health report.
const BOOT: (u32, u32, u32) = (0x0200_000f, 0x0221_480f, 0x0300_803f);
const RC_RECEIVER: u32 = 0x1_0000;
pub(crate) const PREARM_CHECK: u32 = 0x1000_0000;
/// PX4's minimum interval between two health reports (s).
const REPORT_INTERVAL_S: f64 = 2.0;

/// The three SYS_STATUS sensor words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct SensorBits {
    pub present: u32,
    pub enabled: u32,
    pub health: u32,
}

impl Vehicle {
    /// PX4's pre-arm checks (sensors, estimator) have passed: `prearm_s` after boot.
    pub fn prearm_checks_passed(&self, now: Duration) -> bool {
        now.as_secs_f64() >= self.p.prearm_s
    }

    /// Whether PX4 would arm in `mode` now (its `can_arm_mode_flags` bit for that mode): the
    /// pre-arm checks, plus what the mode needs: OFFBOARD a setpoint stream, the manual modes
    /// manual control input, AUTO.MISSION a mission (there is none).
    pub fn can_arm_in(&self, mode: Px4Mode, now: Duration) -> bool {
        if !self.prearm_checks_passed(now) {
            return false;
        }
        match mode.main {
            main_mode::OFFBOARD => self.offboard_signal_present(now),
            main_mode::AUTO => matches!(
                mode.sub,
                auto_sub::LOITER | auto_sub::TAKEOFF | auto_sub::LAND | auto_sub::RTL
            ),
            main_mode::MANUAL
            | main_mode::ALTCTL
            | main_mode::POSCTL
            | main_mode::ACRO
            | main_mode::STABILIZED => self.manual_control_present(now),
            _ => false,
        }
    }

    /// Whether a mode keeps PX4 from arming, so that it is not where the vehicle returns after
    /// disarming (PX4's `modePreventsArming`, and take-off).
    pub(crate) fn prevents_arming(mode: Px4Mode) -> bool {
        mode.main == main_mode::AUTO
            && matches!(
                mode.sub,
                auto_sub::LAND | auto_sub::RTL | auto_sub::TAKEOFF | auto_sub::READY
            )
    }

    /// When SYS_STATUS first shows the checks passed: the first health report (`sensors_s`) or a
    /// later one, 2 s apart, once `prearm_s` is reached; at boot when `prearm_s` is 0.
    fn health_ready_at(&self) -> f64 {
        let (first, pass) = (self.p.sensors_s.max(0.0), self.p.prearm_s);
        if pass <= 0.0 {
            0.0
        } else if pass <= first {
            first
        } else {
            first + REPORT_INTERVAL_S * ((pass - first) / REPORT_INTERVAL_S).ceil()
        }
    }

    /// SYS_STATUS `onboard_control_sensors_{present,enabled,health}` at `now`.
    pub(crate) fn sensor_bits(&self, now: Duration) -> SensorBits {
        let t = now.as_secs_f64();
        let first = self.p.sensors_s.min(self.health_ready_at());
        if t < first {
            return SensorBits {
                present: BOOT.0,
                enabled: BOOT.1,
                health: BOOT.2,
            };
        }
        let mut b = SensorBits {
            present: PRESENT,
            enabled: ENABLED,
            health: SETTLING,
        };
        if t >= self.health_ready_at() {
            b.health = HEALTHY;
            if self.armed || self.can_arm_in(self.mode, now) {
                b.health |= PREARM_CHECK;
            }
        }
        if self.manual_control_present(now) {
            b.present |= RC_RECEIVER;
            b.health |= RC_RECEIVER;
        }
        b
    }
}

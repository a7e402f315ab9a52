//! PX4's failsafe framework for the two inputs a mode can lose (the offboard setpoint stream and
//! manual control), the manual control input itself (a GCS's MANUAL_CONTROL: a virtual joystick)
//! and Position mode, and which link gets STATUSTEXT.
//!
//! A failsafe's action holds only while its condition does (PX4's default clear condition): when
//! the input is back, the vehicle returns to the mode the user chose, with no command. So setpoints
//! that resume after an offboard-loss RTL put PX4 back in OFFBOARD within ~60 ms
//! (`bridge-stall-real-px4.tlog`). A mode the user sets ends the failsafe, so a user's RTL or LAND
//! stays.

use super::dynamics::Reference;
use super::{Link, Task, Vehicle};
use laei_link::px4::{Px4Mode, main_mode};
use laei_transforms::NedPos;
use mavlink::dialects::common::{MavMessage, MavSeverity, MavType};
use std::time::Duration;

/// `COM_RC_LOSS_T`: manual control is lost this long after the last input (s).
const RC_LOSS_T_S: f64 = 0.5;
/// A GCS is connected on a link while its heartbeats are fresher than this (s; PX4's
/// `telemetry_status` HEARTBEAT_TIMEOUT_US).
const GCS_TIMEOUT_S: f64 = 1.5;
/// `MPC_VEL_MANUAL`: horizontal speed at full stick in Position mode (m/s).
const VEL_MANUAL: f64 = 10.0;
/// `MPC_HOLD_DZ`: stick deadzone (fraction of full deflection).
const HOLD_DZ: f64 = 0.1;

/// The manual modes: they need manual control input.
pub(crate) fn is_manual(mode: Px4Mode) -> bool {
    matches!(
        mode.main,
        main_mode::MANUAL
            | main_mode::ALTCTL
            | main_mode::POSCTL
            | main_mode::ACRO
            | main_mode::STABILIZED
    )
}

/// How PX4 names a manual mode in "Switching to … is currently not available".
pub(crate) fn manual_mode_name(main: u8) -> &'static str {
    match main {
        main_mode::MANUAL => "Manual",
        main_mode::ALTCTL => "Altitude",
        main_mode::POSCTL => "Position",
        main_mode::ACRO => "Acro",
        _ => "Stabilized",
    }
}

fn since(now: Duration, t: Duration) -> f64 {
    now.saturating_sub(t).as_secs_f64()
}

impl Vehicle {
    /// Manual control input (a GCS's MANUAL_CONTROL) within `COM_RC_LOSS_T`.
    pub fn manual_control_present(&self, now: Duration) -> bool {
        self.manual
            .is_some_and(|(at, _)| since(now, at) <= RC_LOSS_T_S)
    }

    /// Whether a GCS heartbeat was heard on the onboard link lately (PX4's `is_gcs_connected()`).
    pub fn gcs_connected(&self, now: Duration) -> bool {
        self.gcs_connected_on(now, Link::Onboard)
    }

    /// Whether a GCS heartbeat was heard on `link` lately.
    pub fn gcs_connected_on(&self, now: Duration, link: Link) -> bool {
        self.links[link.index()]
            .gcs_heard_at
            .is_some_and(|at| since(now, at) <= GCS_TIMEOUT_S)
    }

    /// Notes what `link` tells about its peers: GCS heartbeats (per link), manual control (for
    /// the vehicle, whichever link it comes on).
    pub(crate) fn observe(&mut self, now: Duration, link: Link, msg: &MavMessage) {
        match msg {
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                self.links[link.index()].gcs_heard_at = Some(now);
            }
            MavMessage::MANUAL_CONTROL(m) if m.target == self.sysid || m.target == 0 => {
                self.manual = Some((now, [m.x, m.y, m.z, m.r]));
            }
            _ => {}
        }
    }

    /// PX4 sends STATUSTEXT on a link only while a GCS is connected there: the bridge's own
    /// heartbeat (MAV_TYPE_ONBOARD_CONTROLLER) gets none.
    pub(crate) fn gate_statustext(&self, now: Duration, link: Link, out: &mut Vec<MavMessage>) {
        if !self.gcs_connected_on(now, link) {
            out.retain(|m| !matches!(m, MavMessage::STATUSTEXT(_)));
        }
    }

    /// Starts a failsafe when the current mode lost its input, ends it when the input is back.
    ///
    /// Offboard loss after `COM_OF_LOSS_T` (`COM_OBL_RC_ACT` 0, the default): Position mode if
    /// manual control is there, else Return (the recordings: no RC, so AUTO.RTL). Manual control
    /// lost in a manual mode (`NAV_RCL_ACT` 2): Return.
    pub(crate) fn failsafes(&mut self, now: Duration) {
        let manual = self.manual_control_present(now);
        match self.failsafe {
            None => {
                let lost = if self.mode.is_offboard() {
                    self.offboard_signal_lost(now)
                } else {
                    is_manual(self.mode) && !manual
                };
                if lost {
                    let back = self.mode;
                    self.announce(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe activated");
                    let action = if back.is_offboard() && manual {
                        Px4Mode::POSCTL
                    } else {
                        Px4Mode::RTL
                    };
                    self.set_mode(action);
                    self.failsafe = Some(back);
                }
            }
            Some(back) => {
                let clear = if back.is_offboard() {
                    !self.offboard_signal_lost(now)
                } else {
                    manual
                };
                if clear {
                    self.set_mode(back);
                    self.failsafe = None;
                } else if is_manual(self.mode) && !manual {
                    // The fallback itself lost its input.
                    self.set_mode(Px4Mode::RTL);
                }
            }
        }
    }

    /// Position mode: stick x (forward, north at heading 0), y (east), z (throttle, 500 centre)
    /// ask for velocity; inside the deadzone it holds the position where it stopped.
    pub(super) fn posctl(&mut self, hold: Option<NedPos>) -> super::dynamics::Reference {
        let p = self.p.clone();
        let pos = self.k.pos;
        let on_ground =
            self.landed == mavlink::dialects::common::MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        let sticks = self.manual.map_or([0.0; 4], |(_, s)| {
            [
                f64::from(s[0]) / 1000.0,
                f64::from(s[1]) / 1000.0,
                (f64::from(s[2]) - 500.0) / 500.0,
                f64::from(s[3]) / 1000.0,
            ]
        });
        let dz = |v: f64| {
            if v.abs() < HOLD_DZ {
                0.0
            } else {
                v.clamp(-1.0, 1.0)
            }
        };
        let (x, y, z) = (dz(sticks[0]), dz(sticks[1]), dz(sticks[2]));
        if x == 0.0 && y == 0.0 && z == 0.0 {
            if on_ground {
                return Reference::idle(&p);
            }
            let h = match hold {
                Some(h) => h,
                None if self.k.vel.horizontal_speed() < 0.3 && self.k.vel.down.abs() < 0.3 => {
                    self.task = Task::Posctl(Some(pos));
                    pos
                }
                None => return Reference::idle(&p),
            };
            return Reference::hold(h, &p);
        }
        self.task = Task::Posctl(None);
        let vz = if z > 0.0 {
            -z * p.vel_up_max
        } else {
            -z * p.vel_down_max
        };
        let mut r = Reference::idle(&p);
        r.vel = [Some(x * VEL_MANUAL), Some(y * VEL_MANUAL), Some(vz)];
        r
    }
}

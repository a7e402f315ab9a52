//! Point-mass multicopter under a cascaded position → velocity controller, fitted to PX4 SITL
//! (SIH quadrotor) as `docs/px4-sitl-observed.md` § 7 describes: the velocity follows its
//! reference with a first-order lag (`vel_tau_xy`, `vel_tau_z`) towards a fraction of it
//! (`offboard_gain_xy`, `offboard_gain_z` for offboard setpoints: PX4's P loop against SIH's
//! drag), bounded by the acceleration limits, the velocity by the speed limits; the ground
//! (`down = 0`) stops it.

use super::{Setpoint, VehicleParams};
use laei_transforms::{NedPos, NedVel};

const GRAVITY: f64 = 9.80665;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Kinematics {
    pub pos: NedPos,
    pub vel: NedVel,
    /// The last acceleration (for the attitude the model reports).
    pub acc: NedVel,
}

/// What the controller is asked for, per axis (north, east, down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Reference {
    pub pos: [Option<f64>; 3],
    pub vel: [Option<f64>; 3],
    pub acc: [Option<f64>; 3],
    pub max_xy: f64,
    /// Upward speed limit; negative during the start of PX4's take-off ramp (it pushes down).
    pub max_up: f64,
    pub max_down: f64,
    /// The fraction of the velocity reference the vehicle settles at, horizontal and vertical.
    pub gain: [f64; 2],
}

impl Reference {
    /// Nothing asked: stop (zero velocity), and stay put on the ground.
    pub fn idle(p: &VehicleParams) -> Self {
        Self {
            pos: [None; 3],
            vel: [Some(0.0); 3],
            acc: [None; 3],
            max_xy: p.vel_xy_max,
            max_up: p.vel_up_max,
            max_down: p.vel_down_max,
            gain: [1.0, 1.0],
        }
    }

    pub fn hold(at: NedPos, p: &VehicleParams) -> Self {
        Self {
            pos: [Some(at.north), Some(at.east), Some(at.down)],
            vel: [None; 3],
            ..Self::idle(p)
        }
    }

    /// Hold (north, east) and descend at `speed`.
    pub fn descend(north: f64, east: f64, speed: f64, p: &VehicleParams) -> Self {
        Self {
            pos: [Some(north), Some(east), None],
            vel: [None, None, Some(speed)],
            ..Self::idle(p)
        }
    }

    pub fn from_setpoint(sp: &Setpoint, p: &VehicleParams) -> Self {
        Self {
            pos: sp.pos,
            vel: sp.vel,
            acc: sp.acc,
            gain: [p.offboard_gain_xy, p.offboard_gain_z],
            ..Self::idle(p)
        }
    }

    pub fn limit_up(mut self, v: f64) -> Self {
        self.max_up = self.max_up.min(v);
        self
    }

    pub fn limit_xy(mut self, v: f64) -> Self {
        self.max_xy = self.max_xy.min(v);
        self
    }

    /// Whether this asks a vehicle at `pos` to go up.
    pub fn wants_climb(&self, pos: NedPos) -> bool {
        self.pos[2].is_some_and(|d| d < pos.down - 0.1)
            || self.vel[2].is_some_and(|v| v < -0.05)
            || self.acc[2].is_some_and(|a| a < -0.05)
    }

    /// The velocity reference at `pos`, within the speed limits.
    fn velocity(&self, pos: [f64; 3], p: &VehicleParams) -> [f64; 3] {
        let mut v = [0.0; 3];
        for (i, vi) in v.iter_mut().enumerate() {
            *vi =
                self.vel[i].unwrap_or(0.0) + self.pos[i].map_or(0.0, |x| p.pos_gain * (x - pos[i]));
        }
        let h = v[0].hypot(v[1]);
        if h > self.max_xy && h > 0.0 {
            let k = self.max_xy / h;
            v[0] *= k;
            v[1] *= k;
        }
        v[2] = clamp_down(v[2], self.max_up, self.max_down);
        v
    }
}

/// A downward velocity within [-max_up, max_down]; max_up may be negative (then it must go down
/// at least that fast), and the upper bound wins if the two cross.
fn clamp_down(v: f64, max_up: f64, max_down: f64) -> f64 {
    v.max(-max_up).min(max_down)
}

fn arr(v: NedVel) -> [f64; 3] {
    [v.north, v.east, v.down]
}

/// One step of powered flight.
pub(crate) fn integrate(k: &mut Kinematics, r: &Reference, p: &VehicleParams, dt: f64) {
    let pos = [k.pos.north, k.pos.east, k.pos.down];
    let vel = arr(k.vel);
    let vref = r.velocity(pos, p);
    let tau = [p.vel_tau_xy, p.vel_tau_xy, p.vel_tau_z].map(|t| t.max(dt));
    let gain = [r.gain[0], r.gain[0], r.gain[1]];
    let mut a = [0.0; 3];
    for i in 0..3 {
        let tracked = r.pos[i].is_some() || r.vel[i].is_some() || r.acc[i].is_none();
        let fb = if tracked {
            (gain[i] * vref[i] - vel[i]) / tau[i]
        } else {
            0.0
        };
        a[i] = fb + r.acc[i].unwrap_or(0.0);
    }
    let h = a[0].hypot(a[1]);
    if h > p.acc_xy && h > 0.0 {
        a[0] *= p.acc_xy / h;
        a[1] *= p.acc_xy / h;
    }
    a[2] = a[2].clamp(-p.acc_z, p.acc_z);
    if k.pos.down >= 0.0 && vref[2] >= 0.0 && vel[2] >= 0.0 && r.acc[2].is_none_or(|a| a >= 0.0) {
        // On the ground and not asked to lift off: the vehicle sits.
        k.pos.down = 0.0;
        k.vel = NedVel::ZERO;
        k.acc = NedVel::ZERO;
        return;
    }
    let mut v = [vel[0] + a[0] * dt, vel[1] + a[1] * dt, vel[2] + a[2] * dt];
    let h = v[0].hypot(v[1]);
    if h > r.max_xy && h > 0.0 {
        v[0] *= r.max_xy / h;
        v[1] *= r.max_xy / h;
    }
    v[2] = v[2].min(r.max_down).max(-r.max_up.max(0.0));
    k.pos.north += v[0] * dt;
    k.pos.east += v[1] * dt;
    k.pos.down += v[2] * dt;
    if k.pos.down > 0.0 {
        k.pos.down = 0.0;
        v[2] = v[2].min(0.0);
    }
    k.vel = NedVel::new(v[0], v[1], v[2]);
    k.acc = NedVel::new(a[0], a[1], a[2]);
}

/// Motors off: on the ground it sits, in the air it falls.
pub(crate) fn unpowered(k: &mut Kinematics, dt: f64) {
    if k.pos.down >= 0.0 {
        k.pos.down = 0.0;
        k.vel = NedVel::ZERO;
        k.acc = NedVel::ZERO;
        return;
    }
    k.vel.down += GRAVITY * dt;
    k.pos.north += k.vel.north * dt;
    k.pos.east += k.vel.east * dt;
    k.pos.down += k.vel.down * dt;
    k.acc = NedVel::new(0.0, 0.0, GRAVITY);
    if k.pos.down >= 0.0 {
        k.pos.down = 0.0;
        k.vel = NedVel::ZERO;
    }
}

/// Roll and pitch (rad) of a multicopter producing horizontal acceleration `acc` at zero yaw.
pub(crate) fn tilt(acc: NedVel) -> (f64, f64) {
    let roll = acc.east.atan2(GRAVITY);
    let pitch = (-acc.north).atan2(GRAVITY);
    (roll, pitch)
}

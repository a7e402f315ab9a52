//! One physics step of an armed vehicle: failsafes, what the mode asks of the position
//! controller (offboard setpoints after PX4's reaction delay, the take-off ramp, the land speed
//! profile, RTL), the dynamics, the land detector and auto-disarm; and the EKF's ground offset.
//!
//! Numbers and the recordings they come from: `docs/px4-sitl-observed.md` § 7.

use super::dynamics::{self, Reference};
use super::{Setpoint, Task, Vehicle};
use laei_link::px4::Px4Mode;
use laei_transforms::NedPos;
use mavlink::dialects::common::{MavLandedState, MavSeverity};
use rand::Rng;
use std::time::Duration;

fn since(now: Duration, t: Duration) -> f64 {
    now.saturating_sub(t).as_secs_f64()
}

impl Vehicle {
    /// Advances the vehicle to `now` by `dt`: failsafes, the mode's guidance, the physics, the
    /// land detector and auto-disarm.
    pub fn step(&mut self, now: Duration, dt: Duration) {
        let dt_s = dt.as_secs_f64();
        self.ground_drift(dt_s);
        if !self.armed {
            dynamics::unpowered(&mut self.k, dt_s);
            if self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND && self.k.pos.down >= -0.02
            {
                self.landed = MavLandedState::MAV_LANDED_STATE_ON_GROUND;
            }
            return;
        }
        self.failsafes(now);
        let on_ground = self.landed == MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        let spooling = since(now, self.armed_at) < self.p.spoolup_s;
        let mut r = if spooling && on_ground {
            Reference::idle(&self.p)
        } else {
            self.guidance(now)
        };
        if on_ground && !spooling && self.ramp_start.is_none() && r.wants_climb(self.k.pos) {
            self.ramp_start = Some(now);
        }
        if on_ground || self.ramp_start.is_some() {
            r.max_up = r.max_up.min(self.takeoff_ramp(now));
        }
        dynamics::integrate(&mut self.k, &r, &self.p, dt_s);
        self.land_detector(now);
        self.auto_disarm(now);
        self.battery = (self.battery - self.p.battery_drain_per_s * dt_s).max(0.0);
    }

    /// PX4's take-off ramp (`TakeoffHandling`): the upward speed limit starts at
    /// `takeoff_ramp_init` (below zero: the thrust starts under hover) and ramps to
    /// `MPC_TKO_SPEED` over `MPC_TKO_RAMP_T` once the vehicle is spooled up and asked to climb.
    fn takeoff_ramp(&self, now: Duration) -> f64 {
        let p = &self.p;
        match self.ramp_start {
            None => p.takeoff_ramp_init,
            Some(start) => {
                let f = if p.takeoff_ramp_s > 0.0 {
                    since(now, start) / p.takeoff_ramp_s
                } else {
                    1.0
                };
                if f >= 1.0 {
                    f64::INFINITY
                } else {
                    p.takeoff_ramp_init + f * (p.takeoff_speed - p.takeoff_ramp_init)
                }
            }
        }
    }

    /// The offboard setpoint PX4's controller acts on at `now`: the newest one received at least
    /// `offboard_delay_s` ago (the link, the commander's and the controllers' cycles).
    fn delayed_setpoint(&mut self, now: Duration) -> Option<Setpoint> {
        let delay = Duration::from_secs_f64(self.p.offboard_delay_s.max(0.0));
        while self.sp_queue.len() > 1
            && self.sp_queue.get(1).is_some_and(|(t, _)| *t + delay <= now)
        {
            self.sp_queue.pop_front();
        }
        match self.sp_queue.front() {
            Some((t, sp)) if *t + delay <= now => Some(*sp),
            _ => None,
        }
    }

    /// The reference the mode asks of the position controller; moves between task phases.
    fn guidance(&mut self, now: Duration) -> Reference {
        let p = self.p.clone();
        let pos = self.k.pos;
        let in_air = self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        match self.task {
            Task::Offboard => match self.delayed_setpoint(now) {
                Some(sp) => Reference::from_setpoint(&sp, &p),
                None if in_air => Reference::hold(pos, &p),
                None => Reference::idle(&p),
            },
            Task::Hold(None) if !in_air => Reference::idle(&p),
            Task::Hold(None) => {
                self.task = Task::Hold(Some(pos));
                Reference::hold(pos, &p)
            }
            Task::Hold(Some(h)) => Reference::hold(h, &p),
            Task::Posctl(hold) => self.posctl(hold),
            Task::Takeoff(None) => {
                let target = NedPos::new(pos.north, pos.east, pos.down - self.takeoff_alt);
                self.task = Task::Takeoff(Some(target));
                Reference::hold(target, &p).limit_up(p.takeoff_speed)
            }
            Task::Takeoff(Some(t)) => {
                if in_air && pos.down <= t.down + 0.2 {
                    self.mode = Px4Mode::LOITER;
                    self.task = Task::Hold(Some(t));
                }
                Reference::hold(t, &p).limit_up(p.takeoff_speed)
            }
            Task::Land(n, e) => Reference::descend(n, e, self.land_speed(), &p),
            Task::RtlClimb { north, east, down } => {
                if pos.down <= down + 0.3 {
                    self.task = Task::RtlReturn { down };
                }
                Reference::hold(NedPos::new(north, east, down), &p)
            }
            Task::RtlReturn { down } => {
                let home = NedPos::new(self.home.north, self.home.east, down);
                if pos.horizontal_distance(home) < 1.0 && self.k.vel.horizontal_speed() < 1.0 {
                    self.task = Task::Land(home.north, home.east);
                }
                Reference::hold(home, &p).limit_xy(p.rtl_speed)
            }
        }
    }

    /// AUTO.LAND's descent speed at the current height: `MPC_Z_V_AUTO_DN` above
    /// `MPC_LAND_ALT1`, blended down to `MPC_LAND_SPEED` at `MPC_LAND_ALT2`, that below, and the
    /// crawl speed over the last `land_crawl_alt_m`.
    pub(crate) fn land_speed(&self) -> f64 {
        let p = &self.p;
        let alt = self.altitude_above_ground();
        if alt < p.land_crawl_alt_m {
            p.land_crawl_speed
        } else if alt <= p.land_alt2_m {
            p.land_speed
        } else if alt >= p.land_alt1_m || p.land_alt1_m <= p.land_alt2_m {
            p.vel_down_max.max(p.land_speed)
        } else {
            let f = (alt - p.land_alt2_m) / (p.land_alt1_m - p.land_alt2_m);
            p.land_speed + f * (p.vel_down_max - p.land_speed).max(0.0)
        }
    }

    /// Landed → in air above `takeoff_detect_alt_m`; in air → landed `land_detect_s` after the
    /// ground contact (PX4's detector: ground contact, maybe landed, landed, each on a
    /// hysteresis, while the thrust winds down), LANDING meanwhile in AUTO.LAND.
    fn land_detector(&mut self, now: Duration) {
        use MavLandedState::*;
        let alt = self.altitude_above_ground();
        if self.landed == MAV_LANDED_STATE_ON_GROUND {
            if alt > self.p.takeoff_detect_alt_m {
                self.landed = MAV_LANDED_STATE_IN_AIR;
                self.took_off = true;
                self.touchdown_at = None;
                self.contact_since = None;
                self.announce(MavSeverity::MAV_SEVERITY_INFO, "Takeoff detected");
            }
            return;
        }
        let contact = alt <= 0.02 && self.k.vel.down.abs() < 0.3;
        if !contact {
            self.contact_since = None;
        } else if self.contact_since.is_none() {
            self.contact_since = Some(now);
        }
        if self
            .contact_since
            .is_some_and(|t| since(now, t) >= self.p.land_detect_s)
        {
            self.landed = MAV_LANDED_STATE_ON_GROUND;
            self.touchdown_at = Some(now);
            self.contact_since = None;
            self.ramp_start = None;
            self.announce(MavSeverity::MAV_SEVERITY_INFO, "Landing detected");
            return;
        }
        self.landed = if matches!(self.task, Task::Land(..)) {
            MAV_LANDED_STATE_LANDING
        } else {
            MAV_LANDED_STATE_IN_AIR
        };
    }

    /// `COM_DISARM_LAND` after landing is detected; `COM_DISARM_PRELAND` after arming without
    /// taking off.
    fn auto_disarm(&mut self, now: Duration) {
        if !self.armed || self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND {
            return;
        }
        let disarm = match self.touchdown_at {
            Some(t) => since(now, t) >= self.p.disarm_land_s,
            None => !self.took_off && since(now, self.armed_at) >= self.p.disarm_preland_s,
        };
        if disarm {
            self.disarm();
        }
    }

    /// The EKF's height offset on the ground: it wanders between 0 and `ground_z_drift_m`
    /// (reported z below the true ground) at `ground_z_drift_rate`, towards a new seeded target
    /// whenever it reaches one; in the air it keeps its value.
    fn ground_drift(&mut self, dt: f64) {
        let max = self.p.ground_z_drift_m;
        if max <= 0.0 {
            self.z_drift = 0.0;
            self.z_drift_rate = 0.0;
            return;
        }
        if self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND {
            self.z_drift_rate = 0.0;
            return;
        }
        let gap = self.z_drift_target - self.z_drift;
        let step = self.p.ground_z_drift_rate * dt;
        if gap.abs() <= step {
            self.z_drift = self.z_drift_target;
            self.z_drift_rate = 0.0;
            self.z_drift_target = self.drift_rng.gen_range(0.0..=max);
        } else {
            self.z_drift += step.copysign(gap);
            self.z_drift_rate = self.p.ground_z_drift_rate.copysign(gap);
        }
    }
}

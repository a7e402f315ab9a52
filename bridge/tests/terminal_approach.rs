//! The terminal approach flown in closed loop by a vehicle that follows its velocity setpoints the
//! way PX4's velocity loop does: to first order with a 0.55 s time constant (1 / MPC_XY_VEL_P_ACC
//! at PX4's default 1.8) and at most 3 m/s², the command changing at the control rate and reaching
//! the vehicle one setpoint period late. The bridge's side uses the fleet file as it is (its
//! `velocity_lag_s` is 0.6 s, a little more than this vehicle's lag), and the safety filter comes after the
//! approach as in the bridge. From several bearings, speeds and headings just inside the
//! approach's range, the vehicle must settle inside `goal_radius` without running past the goal
//! or reversing; the former profile (`terminal::approach`) is flown beside it for comparison.

use laei_bridge::safety::{SafetyLimits, filter_tracking};
use laei_bridge::terminal::{self, Approach, RANGE};
use laei_config::Fleet;
use laei_transforms::{VmasPos, VmasVel};

/// The vehicle's velocity-loop time constant and acceleration limit (real seconds, m/s²).
const PX4_LAG_S: f64 = 0.55;
const PX4_ACCEL_MPS2: f64 = 3.0;

fn fleet() -> Fleet {
    Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
        .expect("fleet.toml")
}

/// One flight, in metres and seconds.
#[derive(Debug, Clone, Copy, Default)]
struct Flight {
    /// Farthest past the goal along the initial goal direction.
    overshoot_m: f64,
    /// Largest speed away from the goal along that direction.
    reversal_mps: f64,
    /// How often it left `goal_radius` again after first coming within it.
    exits: usize,
    /// When the vehicle came within `goal_radius` for the last time (and stayed).
    settled_s: Option<f64>,
    final_m: f64,
}

/// The units of the fleet file: VMAS units and VMAS seconds to metres and seconds.
struct Units {
    scale: f64,
    ts: f64,
}

impl Units {
    fn m(&self, d: f64) -> f64 {
        d * self.scale
    }
    fn mps(&self, v: f64) -> f64 {
        v * self.scale / self.ts
    }
}

/// A controller: the velocity command at a position and measured velocity, for a goal.
type Controller<'a> = &'a dyn Fn(VmasPos, VmasVel, VmasPos) -> VmasVel;

fn fly(f: &Fleet, start: VmasPos, v0: VmasVel, goal: VmasPos, control: Controller<'_>) -> Flight {
    let ts = f.transform.time_scale;
    let u = Units {
        scale: f.transform.scale_m,
        ts,
    };
    // The vehicle, in VMAS units and VMAS seconds.
    let lag = PX4_LAG_S / ts;
    let a_max = PX4_ACCEL_MPS2 * ts * ts / u.scale;
    let dt = 0.005 / ts;
    let period_steps = (1.0 / (f.control.rate_hz * ts) / dt).round() as usize;
    let delay_steps = (1.0 / (f.control.setpoint_rate_hz * ts) / dt).round() as usize;
    let limits = SafetyLimits {
        v_max: f.guidance.v_max,
        alpha_safe: f.guidance.alpha_safe,
        bounds: f.mission.bounds,
        uav_radius: f.mission.uav_radius,
        brake_accel: f.control.brake_mps2 * ts * ts / u.scale,
        reaction: f.control.reaction_s / ts,
        lag: f.control.velocity_lag_s / ts,
    };
    let e = start.to(goal) * (1.0 / start.distance(goal));
    let r = f.mission.goal_radius;
    let (mut p, mut v) = (start, v0);
    let mut pending: std::collections::VecDeque<(usize, VmasVel)> = Default::default();
    let mut cmd = VmasVel::ZERO;
    let mut out = Flight::default();
    let mut entered = false;
    let steps = (20.0 / ts / dt) as usize;
    for k in 0..steps {
        if k % period_steps == 0 {
            let raw = control(p, v, goal);
            let safe = filter_tracking(p, v, raw, &[], &[], &limits).0;
            pending.push_back((k + delay_steps, safe));
        }
        while pending.front().is_some_and(|(at, _)| *at <= k) {
            cmd = pending.pop_front().map_or(cmd, |(_, c)| c);
        }
        v = v + ((cmd - v) * (1.0 / lag)).clamp_norm(a_max) * dt;
        p = p.advanced(v, dt);
        let d = p.distance(goal);
        out.overshoot_m = out.overshoot_m.max(u.m(goal.to(p).dot(e)));
        out.reversal_mps = out.reversal_mps.max(u.mps(-v.dot(e)));
        if d < r {
            entered = true;
            out.settled_s.get_or_insert(k as f64 * dt * ts);
        } else {
            if entered && out.settled_s.is_some() {
                out.exits += 1;
            }
            out.settled_s = None;
        }
        out.final_m = u.m(d);
    }
    out
}

/// Starts just inside the approach's range and halfway in, from eight bearings around each goal
/// of the fleet, still or at up to v_max toward the goal or 0.4 rad off it; skipped where the
/// vehicle could not stop even with nothing commanded, or outside the fence's margin.
fn cases(f: &Fleet) -> Vec<(VmasPos, VmasVel, VmasPos)> {
    let a_max = PX4_ACCEL_MPS2 * f.transform.time_scale.powi(2) / f.transform.scale_m;
    let lag = PX4_LAG_S / f.transform.time_scale;
    let late =
        (1.0 / f.control.rate_hz + 1.0 / f.control.setpoint_rate_hz) / f.transform.time_scale;
    let [x0, y0, x1, y1] = f.mission.bounds;
    let m = f.mission.uav_radius;
    let mut out = Vec::new();
    for uav in &f.uavs {
        let goal = uav.goal();
        for bearing in 0..8 {
            let th = f64::from(bearing) * std::f64::consts::FRAC_PI_4;
            for d0 in [0.98 * RANGE, 0.5 * RANGE] {
                let start = goal.advanced(VmasVel::new(th.cos(), th.sin()), d0);
                let inside =
                    start.x > x0 + m && start.x < x1 - m && start.y > y0 + m && start.y < y1 - m;
                for share in [0.0, 0.5, 1.0] {
                    let s = share * f.guidance.v_max;
                    let stop = s * s / (2.0 * a_max) + a_max * lag * lag / 2.0 + s * late;
                    if !inside || stop >= d0 {
                        continue;
                    }
                    for off in [0.0, 0.4, -0.4] {
                        let back = th + std::f64::consts::PI + off;
                        out.push((start, VmasVel::new(back.cos(), back.sin()) * s, goal));
                    }
                }
            }
        }
    }
    out
}

#[test]
fn a_lagging_vehicle_settles_on_the_goal_without_overshoot_or_reversal() {
    let f = fleet();
    let ts = f.transform.time_scale;
    let approach = Approach {
        alpha_safe: f.guidance.alpha_safe,
        v_max: f.guidance.v_max,
        period: 1.0 / (f.control.rate_hz * ts),
        lag: f.control.velocity_lag_s / ts,
        brake_accel: f.control.brake_mps2 * ts * ts / f.transform.scale_m,
    };
    let new = |p: VmasPos, v: VmasVel, g: VmasPos| {
        terminal::approach_tracking(p, v, g, &[], &[], &approach).expect("within range, clear")
    };
    let old = |p: VmasPos, _: VmasVel, g: VmasPos| {
        terminal::approach(
            p,
            g,
            &[],
            &[],
            approach.alpha_safe,
            approach.v_max,
            approach.period,
        )
        // Past the range the policy would take over; here the old profile keeps going.
        .unwrap_or_else(|| p.to(g).clamp_norm(approach.v_max))
    };
    let cases = cases(&f);
    assert!(cases.len() >= 100, "only {} cases", cases.len());
    let worst = |flights: &[Flight]| Flight {
        overshoot_m: flights.iter().map(|x| x.overshoot_m).fold(0.0, f64::max),
        reversal_mps: flights.iter().map(|x| x.reversal_mps).fold(0.0, f64::max),
        exits: flights.iter().map(|x| x.exits).max().unwrap_or(0),
        settled_s: flights
            .iter()
            .map(|x| x.settled_s.unwrap_or(f64::INFINITY))
            .reduce(f64::max),
        final_m: flights.iter().map(|x| x.final_m).fold(0.0, f64::max),
    };
    let now: Vec<Flight> = cases
        .iter()
        .map(|(s, v, g)| fly(&f, *s, *v, *g, &new))
        .collect();
    let before: Vec<Flight> = cases
        .iter()
        .map(|(s, v, g)| fly(&f, *s, *v, *g, &old))
        .collect();
    let (now, before) = (worst(&now), worst(&before));
    eprintln!("{} approaches, worst of each:", cases.len());
    eprintln!("  lag-aware profile: {now:.4?}");
    eprintln!("  former profile:    {before:.4?}");
    let r = f.mission.goal_radius * f.transform.scale_m;
    assert!(now.overshoot_m < 0.05, "ran past the goal: {now:?}");
    assert!(now.reversal_mps < 0.05, "reversed: {now:?}");
    assert_eq!(now.exits, 0, "left the goal radius again: {now:?}");
    assert!(now.final_m < 0.1 * r, "did not settle on the goal: {now:?}");
    let settled = now.settled_s.expect("cases");
    assert!(settled < 6.0, "took {settled} s: {now:?}");
    // The comparison shows something: the former profile ran well past the goal and back.
    assert!(before.overshoot_m > r, "{before:?}");
    assert!(before.reversal_mps > 1.0, "{before:?}");
}

//! One control step from the controller's command to the setpoint flown: what the bridge daemon
//! flies and what `laei eval`'s LAEI flies (the in-process methods of `laei-sim` call these, not
//! copies of them).
//!
//! * Learned: the policy's command ([`crate::learned::Learned::command`]), then the terminal
//!   approach ([`terminal::approach_tracking`]: the last stretch flown directly when the way is
//!   clear, at a speed the lagging velocity loop can stop from), then the tracking safety filter
//!   ([`safety::filter_tracking`]).
//! * Fallback (the deterministic navigator) and a failed inference (a zero command): the safety
//!   filter alone.
//!
//! The limits come from the vehicle's [`Plant`] (on the bridge PX4's, from the fleet's `[control]`
//! and the transform's scales; in `laei eval` the evaluation world's point mass) and the current η,
//! in VMAS units ([`StepLimits::new`], [`StepLimits::for_plant`]).

use crate::controller::{CircleObstacle, Neighbor};
use crate::safety::{self, Interventions, SafetyLimits};
use crate::terminal::{self, Approach};
use laei_config::{Control, Guidance};
use laei_policy::metadata::Physics;
use laei_transforms::{VmasPos, VmasVel};

/// The limits one step flies under, in VMAS units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimits {
    pub safety: SafetyLimits,
    pub approach: Approach,
}

/// What the filter and the terminal approach must know of the vehicle they command, in VMAS
/// units: how hard it brakes, how long until a new setpoint takes hold, and its velocity loop's
/// time constant. The bridge's is PX4's, as `[control]` describes it ([`Plant::from_control`]);
/// `laei eval`'s is the evaluation world's point mass ([`Plant::point_mass`]). The pipeline is the
/// same code for both; only the plant it is told about differs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Braking deceleration the filter may count on (units/s²).
    pub brake_accel: f64,
    /// Time at the commanded speed before braking starts (s).
    pub reaction: f64,
    /// Velocity-loop time constant (s); 0 for a vehicle that reaches its setpoint in one step.
    pub lag: f64,
    /// Control period (s).
    pub period: f64,
}

impl Plant {
    /// PX4 as `[control]` gives it (metres and seconds), with the transform's `time_scale` (real
    /// seconds per VMAS second) and `scale_m` (metres per VMAS unit).
    pub fn from_control(control: &Control, time_scale: f64, scale_m: f64) -> Self {
        let ts = time_scale;
        Self {
            brake_accel: control.brake_mps2 * ts * ts / scale_m,
            reaction: control.reaction_s / ts,
            lag: control.velocity_lag_s / ts,
            period: 1.0 / (control.rate_hz * ts),
        }
    }

    /// The training world's point mass (VMAS physics, `laei eval`'s world): a setpoint is reached
    /// in one step `dt` where the force allows (no velocity-loop lag), the command takes hold
    /// within that step (reaction `dt`), and it can always brake at its force limit
    /// `u_range·u_multiplier/mass` (drag only helps; it is not counted).
    pub fn point_mass(p: &Physics) -> Self {
        Self {
            brake_accel: p.u_range * p.u_multiplier / p.mass,
            reaction: p.dt,
            lag: 0.0,
            period: p.dt,
        }
    }
}

impl StepLimits {
    /// From `[control]` (metres and seconds), the transform's `time_scale` (real seconds per VMAS
    /// second) and `scale_m` (metres per VMAS unit), the mission's bounds and UAV radius (VMAS),
    /// and the η in force: the bridge's limits for PX4.
    pub fn new(
        control: &Control,
        time_scale: f64,
        scale_m: f64,
        bounds: [f64; 4],
        uav_radius: f64,
        eta: &Guidance,
    ) -> Self {
        Self::for_plant(
            &Plant::from_control(control, time_scale, scale_m),
            bounds,
            uav_radius,
            eta,
        )
    }

    /// The limits for `plant`, the mission's bounds and UAV radius (VMAS), and the η in force.
    pub fn for_plant(plant: &Plant, bounds: [f64; 4], uav_radius: f64, eta: &Guidance) -> Self {
        Self {
            safety: SafetyLimits {
                v_max: eta.v_max,
                alpha_safe: eta.alpha_safe,
                bounds,
                uav_radius,
                brake_accel: plant.brake_accel,
                reaction: plant.reaction,
                lag: plant.lag,
            },
            approach: Approach {
                alpha_safe: eta.alpha_safe,
                v_max: eta.v_max,
                period: plant.period,
                lag: plant.lag,
                brake_accel: plant.brake_accel,
            },
        }
    }

    /// The same limits under another η (the supervisor's guidance changes `v_max` and `α_safe`).
    pub fn with_eta(mut self, eta: &Guidance) -> Self {
        self.safety.v_max = eta.v_max;
        self.safety.alpha_safe = eta.alpha_safe;
        self.approach.v_max = eta.v_max;
        self.approach.alpha_safe = eta.alpha_safe;
        self
    }
}

/// The learned controller's setpoint: its command `policy_cmd` for the vehicle at `pos` measured
/// at `vel`, replaced by the terminal approach near a clear goal, then filtered.
#[must_use]
pub fn learned_setpoint(
    policy_cmd: VmasVel,
    pos: VmasPos,
    vel: VmasVel,
    goal: VmasPos,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &StepLimits,
) -> (VmasVel, Interventions) {
    let raw = terminal::approach_tracking(pos, vel, goal, neighbors, obstacles, &lim.approach)
        .unwrap_or(policy_cmd);
    filtered_setpoint(raw, pos, vel, neighbors, obstacles, lim)
}

/// Any other command's setpoint (the fallback navigator's, or zero after a failed inference):
/// the safety filter alone.
#[must_use]
pub fn filtered_setpoint(
    cmd: VmasVel,
    pos: VmasPos,
    vel: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
    lim: &StepLimits,
) -> (VmasVel, Interventions) {
    safety::filter_tracking(pos, vel, cmd, neighbors, obstacles, &lim.safety)
}

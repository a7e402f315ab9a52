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
//! The limits come from the fleet's `[control]`, the transform's scales and the current η, in
//! VMAS units ([`StepLimits::new`]).

use crate::controller::{CircleObstacle, Neighbor};
use crate::safety::{self, Interventions, SafetyLimits};
use crate::terminal::{self, Approach};
use laei_config::{Control, Guidance};
use laei_transforms::{VmasPos, VmasVel};

/// The limits one step flies under, in VMAS units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimits {
    pub safety: SafetyLimits,
    pub approach: Approach,
}

impl StepLimits {
    /// From `[control]` (metres and seconds), the transform's `time_scale` (real seconds per VMAS
    /// second) and `scale_m` (metres per VMAS unit), the mission's bounds and UAV radius (VMAS),
    /// and the η in force.
    pub fn new(
        control: &Control,
        time_scale: f64,
        scale_m: f64,
        bounds: [f64; 4],
        uav_radius: f64,
        eta: &Guidance,
    ) -> Self {
        let ts = time_scale;
        let brake_accel = control.brake_mps2 * ts * ts / scale_m;
        let lag = control.velocity_lag_s / ts;
        Self {
            safety: SafetyLimits {
                v_max: eta.v_max,
                alpha_safe: eta.alpha_safe,
                bounds,
                uav_radius,
                brake_accel,
                reaction: control.reaction_s / ts,
                lag,
            },
            approach: Approach {
                alpha_safe: eta.alpha_safe,
                v_max: eta.v_max,
                period: 1.0 / (control.rate_hz * ts),
                lag,
                brake_accel,
            },
        }
    }
}

impl StepLimits {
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

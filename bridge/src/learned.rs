//! The learned controller: the observation the training scenario saw, the ONNX policy, one step
//! of the scenario's dynamics from the measured velocity to a velocity setpoint. The safety
//! filter comes after it, as after the fallback.

use crate::controller::{CircleObstacle, Neighbor};
use laei_policy::observation::{Body, OBS_DIM, ObservationBuilder};
use laei_policy::{Policy, PolicyError, dynamics};
use laei_transforms::{VmasPos, VmasVel};

#[derive(Debug)]
pub struct Learned {
    policy: Policy,
    builder: ObservationBuilder,
    obs: [f64; OBS_DIM],
    last: Option<laei_policy::Action>,
}

/// Only so that a test bridge (which the model check clones) is `Clone`; those fly the fallback.
#[cfg(test)]
impl Clone for Learned {
    fn clone(&self) -> Self {
        unreachable!("the model check clones bridges without a learned policy")
    }
}

impl Learned {
    pub fn new(policy: Policy) -> Self {
        let builder = ObservationBuilder::new(policy.metadata().obs_spec());
        Self {
            policy,
            builder,
            obs: [0.0; OBS_DIM],
            last: None,
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The last observation built (for logs and tests).
    pub fn observation(&self) -> &[f64; OBS_DIM] {
        &self.obs
    }

    /// The policy's last action (`None` before the first, or after a failed inference).
    pub fn last_action(&self) -> Option<laei_policy::Action> {
        self.last
    }

    /// The velocity setpoint (VMAS units) the policy asks for, before the safety filter.
    pub fn command(
        &mut self,
        pos: VmasPos,
        vel: VmasVel,
        goal: VmasPos,
        neighbors: &[Neighbor],
        obstacles: &[CircleObstacle],
        eta: [f64; 6],
    ) -> Result<VmasVel, PolicyError> {
        self.builder.build(
            Body { pos, vel },
            goal,
            neighbors,
            obstacles,
            eta,
            &mut self.obs,
        );
        self.last = None;
        let action = self.policy.act(&self.obs)?;
        self.last = Some(action);
        let physics = self.policy.metadata().physics;
        Ok(dynamics::velocity_after_step(&physics, vel, action.force))
    }
}

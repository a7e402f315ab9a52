//! The learned controller: the observation the training scenario saw, the ONNX policy, one step
//! of the scenario's dynamics from the measured velocity to a velocity setpoint. The safety
//! filter comes after it, as after the fallback.

use crate::controller::CircleObstacle;
use crate::navigator::NeighborInfo;
use laei_policy::observation::{Body, Disc, OBS_DIM, ObservationBuilder};
use laei_policy::{Policy, PolicyError, dynamics};
use laei_transforms::{VmasPos, VmasVel};

#[derive(Debug)]
pub struct Learned {
    policy: Policy,
    builder: ObservationBuilder,
    obs: [f64; OBS_DIM],
    others: Vec<Body>,
    discs: Vec<Disc>,
}

impl Learned {
    pub fn new(policy: Policy) -> Self {
        let builder = ObservationBuilder::new(policy.metadata().obs_spec());
        Self {
            policy,
            builder,
            obs: [0.0; OBS_DIM],
            others: Vec::new(),
            discs: Vec::new(),
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The last observation built (for logs and tests).
    pub fn observation(&self) -> &[f64; OBS_DIM] {
        &self.obs
    }

    /// The velocity setpoint (VMAS units) the policy asks for, before the safety filter.
    #[allow(clippy::too_many_arguments)]
    pub fn command(
        &mut self,
        pos: VmasPos,
        vel: VmasVel,
        goal: VmasPos,
        neighbors: &[NeighborInfo],
        obstacles: &[CircleObstacle],
        eta: [f64; 6],
    ) -> Result<VmasVel, PolicyError> {
        self.others.clear();
        self.others.extend(neighbors.iter().map(|n| Body {
            pos: n.pos,
            vel: n.vel,
        }));
        if self.discs.len() != obstacles.len() {
            self.discs = obstacles
                .iter()
                .map(|o| Disc {
                    center: o.center,
                    radius: o.radius,
                })
                .collect();
        }
        self.builder.build(
            Body { pos, vel },
            goal,
            &self.others,
            &self.discs,
            eta,
            &mut self.obs,
        );
        let action = self.policy.act(&self.obs)?;
        let physics = self.policy.metadata().physics;
        Ok(dynamics::velocity_after_step(&physics, vel, action.force))
    }
}

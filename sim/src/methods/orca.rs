//! ORCA (van den Berg, Guy, Lin & Manocha, "Reciprocal n-body collision avoidance", 2011) through
//! the `dodgy_2d` crate's per-agent `Agent::compute_avoiding_velocity` (not its `Simulator`,
//! which skips near neighbours). Each UAV prefers the straight line to its goal at ≤ `v_max`
//! (slowing onto it, as every method) and takes the ORCA velocity closest to it.
//!
//! Radii follow η: two UAVs keep `α_safe` centre to centre (each agent's ORCA radius is
//! `α_safe/2`), and the obstacle margin is `α_safe` from each obstacle's surface, as the
//! safety filter keeps. Obstacles are closed counter-clockwise 16-gons circumscribing each disc.
//! Neighbours within 1 unit (the policy's sensing range) are considered, failed UAVs among them
//! with zero velocity and full responsibility on the live one. Horizons: 2 s for UAVs, 1 s for
//! obstacles; the time step is the world's.

use super::{Method, View, seek};
use crate::SimError;
use crate::scenario::Scenario;
use dodgy_2d::{Agent, AvoidanceOptions, Obstacle, Vec2};
use laei_transforms::{VmasPos, VmasVel};
use std::borrow::Cow;

const SIDES: usize = 16;
const RANGE: f64 = 1.0;
const TIME_HORIZON: f32 = 2.0;
const OBSTACLE_TIME_HORIZON: f32 = 1.0;

#[derive(Debug, Clone, Default)]
pub struct Orca {
    goals: Vec<VmasPos>,
    obstacles: Vec<Obstacle>,
    radius: f32,
    margin: f32,
    v_max: f64,
    dt: f64,
}

impl Orca {
    pub fn new() -> Self {
        Self::default()
    }
}

fn v2(p: VmasPos) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

impl Method for Orca {
    fn name(&self) -> &str {
        "ORCA"
    }

    fn reset(&mut self, scn: &Scenario) -> Result<(), SimError> {
        self.goals = scn.goals();
        let eta = scn.eta();
        self.v_max = eta.v_max;
        self.dt = scn.dt();
        self.radius = (eta.alpha_safe / 2.0).max(scn.uav_radius()) as f32;
        self.margin = eta.alpha_safe as f32;
        let grow = 1.0 / (std::f64::consts::PI / SIDES as f64).cos();
        self.obstacles = scn
            .obstacles()
            .iter()
            .map(|o| Obstacle::Closed {
                vertices: (0..SIDES)
                    .map(|k| {
                        let a = 2.0 * std::f64::consts::PI * k as f64 / SIDES as f64;
                        let r = o.radius * grow;
                        Vec2::new(
                            (o.center.x + r * a.cos()) as f32,
                            (o.center.y + r * a.sin()) as f32,
                        )
                    })
                    .collect(),
            })
            .collect();
        Ok(())
    }

    fn command(&mut self, view: &View<'_>, out: &mut [VmasVel]) -> Result<(), SimError> {
        let agents: Vec<Agent> = view
            .bodies
            .iter()
            .zip(view.alive)
            .map(|(b, alive)| Agent {
                position: v2(b.pos),
                velocity: if *alive {
                    Vec2::new(b.vel.x as f32, b.vel.y as f32)
                } else {
                    Vec2::ZERO
                },
                radius: self.radius,
                // A failed UAV does not move: the live one takes all of the avoidance.
                avoidance_responsibility: if *alive { 1.0 } else { 1e-6 },
            })
            .collect();
        let obstacles: Vec<Cow<'_, Obstacle>> = self.obstacles.iter().map(Cow::Borrowed).collect();
        let opts = AvoidanceOptions {
            obstacle_margin: self.margin,
            time_horizon: TIME_HORIZON,
            obstacle_time_horizon: OBSTACLE_TIME_HORIZON,
        };
        for (i, me) in agents.iter().enumerate() {
            if !view.alive.get(i).copied().unwrap_or(false) {
                continue;
            }
            let (Some(b), Some(goal)) = (view.bodies.get(i), self.goals.get(i)) else {
                continue;
            };
            let neighbours: Vec<Cow<'_, Agent>> = agents
                .iter()
                .enumerate()
                .filter(|(j, a)| *j != i && a.position.distance(me.position) <= RANGE as f32)
                .map(|(_, a)| Cow::Borrowed(a))
                .collect();
            let preferred = seek(b.pos, *goal, self.v_max, self.dt);
            let v = me.compute_avoiding_velocity(
                &neighbours,
                &obstacles,
                Vec2::new(preferred.x as f32, preferred.y as f32),
                self.v_max as f32,
                self.dt as f32,
                &opts,
            );
            if let Some(o) = out.get_mut(i) {
                *o = VmasVel::new(f64::from(v.x), f64::from(v.y));
            }
        }
        Ok(())
    }

    fn goals(&self) -> Vec<VmasPos> {
        self.goals.clone()
    }
}

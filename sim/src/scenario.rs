//! One evaluation scenario: the fleet it flies (starts, goals, obstacles, η) and the physics of
//! the training scenario, what every method and the episode read.

use laei_config::{Fleet, Guidance};
use laei_policy::metadata::Physics;
use laei_policy::observation::Disc;
use laei_transforms::VmasPos;

/// One scenario: who starts where, where they go, what is in the way.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    /// `None` for the canonical scenario (`fleet.toml`), else the `random_fleet` seed.
    pub seed: Option<u64>,
    pub fleet: Fleet,
    pub physics: Physics,
}

impl Scenario {
    pub fn new(fleet: Fleet, seed: Option<u64>, physics: Physics) -> Self {
        Self {
            name: seed.map_or_else(|| "canonical".to_string(), |s| format!("seed {s}")),
            seed,
            fleet,
            physics,
        }
    }
    pub fn starts(&self) -> Vec<VmasPos> {
        self.fleet.uavs.iter().map(|u| u.start()).collect()
    }
    pub fn goals(&self) -> Vec<VmasPos> {
        self.fleet.uavs.iter().map(|u| u.goal()).collect()
    }
    pub fn obstacles(&self) -> Vec<Disc> {
        self.fleet
            .obstacles
            .iter()
            .map(|o| Disc {
                center: o.center(),
                radius: o.radius,
            })
            .collect()
    }
    pub fn eta(&self) -> Guidance {
        self.fleet.guidance
    }
    pub fn uav_radius(&self) -> f64 {
        self.fleet.mission.uav_radius
    }
    pub fn goal_radius(&self) -> f64 {
        self.fleet.mission.goal_radius
    }
    pub fn bounds(&self) -> [f64; 4] {
        self.fleet.mission.bounds
    }
    pub fn dt(&self) -> f64 {
        self.physics.dt
    }
}

//! All vehicles in one world NED frame, the obstacles, and the ground truth: collisions,
//! separations, clearances, trajectories.
//!
//! World NED: `world = local + offset`, where each vehicle's offset is its start position mapped by
//! the fleet transform with the VMAS origin at world (0, 0) (vehicles boot on the ground, so the
//! offset's `down` is 0). Obstacles are vertical cylinders of infinite height.

use crate::MockError;
use crate::vehicle::{Vehicle, VehicleParams};
use laei_config::Fleet;
use laei_transforms::{NedPos, Transform};
use mavlink::dialects::common::MavLandedState;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// A vehicle counts as airborne above this height, metres.
pub const AIRBORNE_M: f64 = 0.1;

/// A vertical cylinder in world NED.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObstacleM {
    pub north: f64,
    pub east: f64,
    pub radius_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Body radius of every UAV, metres.
    pub uav_radius_m: f64,
    pub obstacles: Vec<ObstacleM>,
    /// The fleet transform with its VMAS origin at world (0, 0): for VMAS coordinates in reports.
    pub frame: Transform,
    /// Trajectory samples per second.
    pub trajectory_hz: f64,
    /// Samples kept per trajectory before it is thinned ([`MAX_TRAJECTORY`]).
    pub max_trajectory: usize,
}

/// Samples kept per vehicle trajectory (at 5 Hz: the first 6.8 min in full, then thinned).
pub const MAX_TRAJECTORY: usize = 2048;

/// One trajectory sample: world NED and the VMAS position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajSample {
    pub t: f64,
    pub north: f64,
    pub east: f64,
    pub down: f64,
    pub x: f64,
    pub y: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalState {
    pub mode: String,
    pub armed: bool,
    pub landed_state: String,
    pub north: f64,
    pub east: f64,
    pub down: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleReport {
    pub index: usize,
    pub id: u32,
    pub sysid: u8,
    pub killed: bool,
    pub collisions_uav: u64,
    pub collisions_obstacle: u64,
    /// Minimum 3-D centre distance to another UAV while both were airborne.
    pub min_separation_m: Option<f64>,
    /// Minimum horizontal distance from the centre to an obstacle's surface while airborne
    /// (negative inside the cylinder).
    pub min_obstacle_clearance_m: Option<f64>,
    pub path_length_m: f64,
    #[serde(rename = "final")]
    pub final_state: FinalState,
    pub trajectory: Vec<TrajSample>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    /// Contact onsets: UAV–UAV pairs once each, plus UAV–obstacle.
    pub collisions: u64,
    pub min_separation_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldReport {
    pub vehicles: Vec<VehicleReport>,
    pub totals: Totals,
    pub sim_time_s: f64,
    /// Simulated seconds per real second (`None` when the world ran on a virtual clock only).
    pub real_time_factor: Option<f64>,
}

#[derive(Debug, Clone)]
struct Slot {
    id: u32,
    offset: NedPos,
    vehicle: Vehicle,
    killed: bool,
    last: NedPos,
    path: f64,
    collisions_uav: u64,
    collisions_obstacle: u64,
    min_sep: Option<f64>,
    min_clear: Option<f64>,
    trajectory: Vec<TrajSample>,
}

/// The vehicles and the ground truth.
#[derive(Debug, Clone)]
pub struct World {
    cfg: WorldConfig,
    slots: Vec<Slot>,
    uav_contact: Vec<Vec<bool>>,
    obstacle_contact: Vec<Vec<bool>>,
    collisions: u64,
    now: Duration,
    next_sample: Duration,
    /// Trajectory samples are taken every `stride / trajectory_hz`; the stride doubles (and
    /// every other sample is dropped) whenever a trajectory reaches [`MAX_TRAJECTORY`], so a
    /// long flight keeps its whole path in bounded memory.
    traj_stride: u32,
    real_elapsed: Option<Duration>,
}

fn min_opt(a: Option<f64>, b: f64) -> Option<f64> {
    Some(a.map_or(b, |a| a.min(b)))
}

impl World {
    pub fn new(cfg: WorldConfig) -> Self {
        Self {
            cfg,
            slots: Vec::new(),
            uav_contact: Vec::new(),
            obstacle_contact: Vec::new(),
            collisions: 0,
            now: Duration::ZERO,
            next_sample: Duration::ZERO,
            traj_stride: 1,
            real_elapsed: None,
        }
    }

    /// The world of a fleet file: one vehicle per `[[uav]]` (sysid from the file), its geodetic
    /// origin moved by its world offset from `params`' origin, which is world (0, 0).
    pub fn from_fleet(fleet: &Fleet, params: &VehicleParams) -> Result<Self, MockError> {
        let t = &fleet.transform;
        let frame = Transform::new(
            t.scale_m,
            t.heading_deg,
            0.0,
            0.0,
            t.altitude_m,
            t.time_scale,
        )?;
        let obstacles = fleet
            .obstacles
            .iter()
            .map(|o| {
                let c = frame.to_ned(o.center());
                ObstacleM {
                    north: c.north,
                    east: c.east,
                    radius_m: frame.len_to_m(o.radius),
                }
            })
            .collect();
        let cfg = WorldConfig {
            uav_radius_m: frame.len_to_m(fleet.mission.uav_radius),
            obstacles,
            frame,
            trajectory_hz: 5.0,
            max_trajectory: MAX_TRAJECTORY,
        };
        let mut world = World::new(cfg);
        for (i, uav) in fleet.uavs.iter().enumerate() {
            let s = frame.to_ned(uav.start());
            let offset = NedPos::new(s.north, s.east, 0.0);
            let mut p = params.clone();
            let lat0 = p.origin_lat_deg;
            p.origin_lat_deg += (offset.north / 6_378_137.0).to_degrees();
            p.origin_lon_deg +=
                (offset.east / (6_378_137.0 * lat0.to_radians().cos())).to_degrees();
            p.seed = params.seed.wrapping_add(i as u64);
            world.add_vehicle(uav.id, Vehicle::new(uav.sysid(), p), offset);
        }
        Ok(world)
    }

    /// Adds a vehicle whose local origin is at world `offset`; returns its index.
    pub fn add_vehicle(&mut self, id: u32, vehicle: Vehicle, offset: NedPos) -> usize {
        let last = add(vehicle.position(), offset);
        self.slots.push(Slot {
            id,
            offset,
            vehicle,
            killed: false,
            last,
            path: 0.0,
            collisions_uav: 0,
            collisions_obstacle: 0,
            min_sep: None,
            min_clear: None,
            trajectory: Vec::new(),
        });
        let n = self.slots.len();
        for row in &mut self.uav_contact {
            row.push(false);
        }
        self.uav_contact.push(vec![false; n]);
        self.obstacle_contact
            .push(vec![false; self.cfg.obstacles.len()]);
        n - 1
    }

    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }
    pub fn len(&self) -> usize {
        self.slots.len()
    }
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
    /// Simulated time of the last step.
    pub fn time(&self) -> Duration {
        self.now
    }
    pub fn vehicle(&self, index: usize) -> Option<&Vehicle> {
        self.slots.get(index).map(|s| &s.vehicle)
    }
    pub fn vehicle_mut(&mut self, index: usize) -> Option<&mut Vehicle> {
        self.slots.get_mut(index).map(|s| &mut s.vehicle)
    }
    /// Fleet id of the vehicle at `index`.
    pub fn id(&self, index: usize) -> Option<u32> {
        self.slots.get(index).map(|s| s.id)
    }
    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.slots.iter().position(|s| s.id == id)
    }
    pub fn offset(&self, index: usize) -> Option<NedPos> {
        self.slots.get(index).map(|s| s.offset)
    }
    pub fn world_position(&self, index: usize) -> Option<NedPos> {
        self.slots
            .get(index)
            .map(|s| add(s.vehicle.position(), s.offset))
    }
    pub fn is_killed(&self, index: usize) -> bool {
        self.slots.get(index).is_some_and(|s| s.killed)
    }
    /// UAV–UAV plus UAV–obstacle contact onsets so far.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }
    pub fn vehicle_collisions(&self, index: usize) -> u64 {
        self.slots
            .get(index)
            .map_or(0, |s| s.collisions_uav + s.collisions_obstacle)
    }

    /// The vehicle stops talking and freezes where it is (hovering): it stays an obstacle.
    /// False when there is no such vehicle.
    pub fn kill(&mut self, index: usize) -> bool {
        let Some(s) = self.slots.get_mut(index) else {
            return false;
        };
        s.killed = true;
        s.vehicle.freeze();
        true
    }

    /// For the report's real-time factor.
    pub fn set_real_elapsed(&mut self, real: Duration) {
        self.real_elapsed = Some(real);
    }

    /// Steps every live vehicle to `now` by `dt`, then updates the ground truth.
    pub fn step(&mut self, now: Duration, dt: Duration) {
        self.now = now;
        for s in self.slots.iter_mut().filter(|s| !s.killed) {
            s.vehicle.step(now, dt);
        }
        let pos: Vec<NedPos> = self
            .slots
            .iter()
            .map(|s| add(s.vehicle.position(), s.offset))
            .collect();
        let airborne: Vec<bool> = pos.iter().map(|p| p.altitude() > AIRBORNE_M).collect();
        for (s, p) in self.slots.iter_mut().zip(&pos) {
            s.path += s.last.distance(*p);
            s.last = *p;
        }
        let contact = 2.0 * self.cfg.uav_radius_m;
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let both = airborne[i] && airborne[j];
                let d = pos[i].distance(pos[j]);
                if both {
                    self.slots[i].min_sep = min_opt(self.slots[i].min_sep, d);
                    self.slots[j].min_sep = min_opt(self.slots[j].min_sep, d);
                }
                let touching = both && d < contact;
                if touching && !self.uav_contact[i][j] {
                    self.collisions += 1;
                    self.slots[i].collisions_uav += 1;
                    self.slots[j].collisions_uav += 1;
                }
                self.uav_contact[i][j] = touching;
            }
            for (k, o) in self.cfg.obstacles.iter().enumerate() {
                let h = (pos[i].north - o.north).hypot(pos[i].east - o.east);
                if airborne[i] {
                    self.slots[i].min_clear = min_opt(self.slots[i].min_clear, h - o.radius_m);
                }
                let touching = airborne[i] && h < self.cfg.uav_radius_m + o.radius_m;
                if touching && !self.obstacle_contact[i][k] {
                    self.collisions += 1;
                    self.slots[i].collisions_obstacle += 1;
                }
                self.obstacle_contact[i][k] = touching;
            }
        }
        if now >= self.next_sample && self.cfg.trajectory_hz > 0.0 {
            if self
                .slots
                .iter()
                .any(|s| s.trajectory.len() >= self.cfg.max_trajectory)
            {
                for s in &mut self.slots {
                    let mut k = 0;
                    s.trajectory.retain(|_| {
                        k += 1;
                        k % 2 == 1
                    });
                }
                self.traj_stride = self.traj_stride.saturating_mul(2);
            }
            let period =
                Duration::from_secs_f64(f64::from(self.traj_stride) / self.cfg.trajectory_hz);
            let t = now.as_secs_f64();
            for (s, p) in self.slots.iter_mut().zip(&pos) {
                let v = self.cfg.frame.to_vmas(*p);
                s.trajectory.push(TrajSample {
                    t,
                    north: p.north,
                    east: p.east,
                    down: p.down,
                    x: v.x,
                    y: v.y,
                });
            }
            self.next_sample += period;
            if self.next_sample <= now {
                self.next_sample = now + period;
            }
        }
    }

    pub fn report(&self) -> WorldReport {
        let vehicles: Vec<VehicleReport> = self
            .slots
            .iter()
            .enumerate()
            .map(|(index, s)| {
                let v = &s.vehicle;
                let p = add(v.position(), s.offset);
                VehicleReport {
                    index,
                    id: s.id,
                    sysid: v.sysid(),
                    killed: s.killed,
                    collisions_uav: s.collisions_uav,
                    collisions_obstacle: s.collisions_obstacle,
                    min_separation_m: s.min_sep,
                    min_obstacle_clearance_m: s.min_clear,
                    path_length_m: s.path,
                    final_state: FinalState {
                        mode: v.mode().name(),
                        armed: v.armed(),
                        landed_state: landed_name(v.landed_state()),
                        north: p.north,
                        east: p.east,
                        down: p.down,
                    },
                    trajectory: s.trajectory.clone(),
                }
            })
            .collect();
        let min_separation_m = vehicles
            .iter()
            .filter_map(|v| v.min_separation_m)
            .reduce(f64::min);
        let sim = self.now.as_secs_f64();
        WorldReport {
            vehicles,
            totals: Totals {
                collisions: self.collisions,
                min_separation_m,
            },
            sim_time_s: sim,
            real_time_factor: self
                .real_elapsed
                .filter(|r| !r.is_zero())
                .map(|r| sim / r.as_secs_f64()),
        }
    }
}

fn add(p: NedPos, o: NedPos) -> NedPos {
    NedPos::new(p.north + o.north, p.east + o.east, p.down + o.down)
}

/// `MAV_LANDED_STATE_IN_AIR` → `IN_AIR`.
pub fn landed_name(s: MavLandedState) -> String {
    format!("{s:?}")
        .trim_start_matches("MAV_LANDED_STATE_")
        .to_string()
}

#[cfg(test)]
mod tests;

//! The fallback autonomy as a whole: the [`planner`](crate::planner) keeps a path around the
//! static world, the [`controller`](crate::controller) flies toward the farthest path vertex in
//! view while avoiding neighbours. The safety filter comes after it.

use crate::controller::{self, CircleObstacle, ControlParams, Gains, Neighbor};
use crate::planner::{Keepout, OccupancyGrid};
use laei_transforms::{VmasPos, VmasVel};

/// A neighbour as the navigator sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighborInfo {
    pub pos: VmasPos,
    pub vel: VmasVel,
    /// Not going anywhere (silent, or holding at its goal): planned around like an obstacle.
    pub stationary: bool,
}

/// Plans are remade at least this often (s), and whenever the static world changes.
const REPLAN_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct Navigator {
    gains: Gains,
    /// The grid of the static world the path was planned on; it changes only with the plan.
    grid: Option<OccupancyGrid>,
    path: Vec<VmasPos>,
    planned_at: Option<f64>,
    key: Vec<(i64, i64)>,
    goal: Option<VmasPos>,
    plans: u64,
}

impl Navigator {
    pub fn new(gains: Gains) -> Self {
        Self {
            gains,
            grid: None,
            path: Vec::new(),
            planned_at: None,
            key: Vec::new(),
            goal: None,
            plans: 0,
        }
    }

    pub fn path(&self) -> &[VmasPos] {
        &self.path
    }

    pub fn plans(&self) -> u64 {
        self.plans
    }

    /// The velocity command at time `t` (s).
    #[allow(clippy::too_many_arguments)]
    pub fn command(
        &mut self,
        t: f64,
        pos: VmasPos,
        vel: VmasVel,
        goal: VmasPos,
        neighbors: &[NeighborInfo],
        obstacles: &[CircleObstacle],
        p: &ControlParams,
        bounds: [f64; 4],
    ) -> VmasVel {
        let keepouts: Vec<Keepout> = obstacles
            .iter()
            .map(|o| Keepout {
                center: o.center,
                radius: o.radius + p.uav_radius + p.alpha_safe,
            })
            .chain(neighbors.iter().filter(|n| n.stationary).map(|n| Keepout {
                center: n.pos,
                radius: 2.0 * p.uav_radius + p.alpha_safe,
            }))
            .collect();
        // The static world, rounded to a few centimetres at 10 m/unit, decides when to replan.
        let key: Vec<(i64, i64)> = keepouts
            .iter()
            .map(|k| ((k.center.x * 200.0) as i64, (k.center.y * 200.0) as i64))
            .collect();
        let stale = self.planned_at.is_none_or(|at| t - at >= REPLAN_S)
            || key != self.key
            || self.goal != Some(goal);
        let grid = match self.grid.take() {
            Some(grid) if !stale => grid,
            _ => {
                // Paths stay where the safety filter lets the vehicle go: a body radius off the
                // geofence, where no outward motion is allowed.
                let m = p.uav_radius;
                let inner = [bounds[0] + m, bounds[1] + m, bounds[2] - m, bounds[3] - m];
                let area = if inner[0] < inner[2] && inner[1] < inner[3] {
                    inner
                } else {
                    bounds
                };
                let cell =
                    (p.alpha_safe / 4.0).max((area[2] - area[0]).max(area[3] - area[1]) / 120.0);
                OccupancyGrid::new(area, cell, &keepouts)
            }
        };
        if stale {
            self.path = grid.plan(pos, goal);
            self.planned_at = Some(t);
            self.key = key;
            self.goal = Some(goal);
            self.plans += 1;
        }
        // The farthest vertex we can see; the path's start is where we were when it was made.
        let waypoint = self
            .path
            .iter()
            .rev()
            .find(|w| grid.line_free(pos, **w))
            .or_else(|| self.path.get(1))
            .copied()
            .unwrap_or(goal);
        self.grid = Some(grid);
        let moving: Vec<Neighbor> = neighbors
            .iter()
            .map(|n| Neighbor {
                pos: n.pos,
                vel: n.vel,
            })
            .collect();
        controller::local_controller(pos, vel, goal, waypoint, &moving, obstacles, p, &self.gains)
    }
}

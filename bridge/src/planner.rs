//! A grid A* planner over the static world: obstacles inflated by `α_safe`, plus neighbours that
//! stand still (silent, or holding at their goal). The controller seeks the farthest vertex of
//! the smoothed path it can see, so potential-field local minima (a wall of obstacles, a gap
//! between an obstacle and a stopped UAV too narrow to pass) do not trap it.
//!
//! Cells inside an inflated disc are not forbidden but cost [`BLOCKED_COST`] times more, so a
//! path always exists (a UAV that starts inside a margin still gets out) and free space is
//! always preferred.

use laei_transforms::VmasPos;
use pathfinding::prelude::astar;

/// Extra cost per step through an inflated cell.
pub const BLOCKED_COST: u32 = 50;

/// A disc the path should stay out of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keepout {
    pub center: VmasPos,
    pub radius: f64,
}

/// A grid over the mission bounds.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    origin: VmasPos,
    cell: f64,
    nx: i32,
    ny: i32,
    blocked: Vec<bool>,
}

impl OccupancyGrid {
    pub fn new(bounds: [f64; 4], cell: f64, keepouts: &[Keepout]) -> Self {
        let nx = (((bounds[2] - bounds[0]) / cell).ceil() as i32).max(1);
        let ny = (((bounds[3] - bounds[1]) / cell).ceil() as i32).max(1);
        let origin = VmasPos::new(bounds[0], bounds[1]);
        let mut g = OccupancyGrid {
            origin,
            cell,
            nx,
            ny,
            blocked: vec![false; (nx * ny) as usize],
        };
        for k in keepouts {
            let (cx, cy) = g.cell_of(k.center);
            let r = (k.radius / cell).ceil() as i32 + 1;
            for y in (cy - r).max(0)..=(cy + r).min(ny - 1) {
                for x in (cx - r).max(0)..=(cx + r).min(nx - 1) {
                    if g.center(x, y).distance(k.center) < k.radius {
                        g.blocked[(y * nx + x) as usize] = true;
                    }
                }
            }
        }
        g
    }

    fn cell_of(&self, p: VmasPos) -> (i32, i32) {
        let x = ((p.x - self.origin.x) / self.cell).floor() as i32;
        let y = ((p.y - self.origin.y) / self.cell).floor() as i32;
        (x.clamp(0, self.nx - 1), y.clamp(0, self.ny - 1))
    }

    fn center(&self, x: i32, y: i32) -> VmasPos {
        VmasPos::new(
            self.origin.x + (f64::from(x) + 0.5) * self.cell,
            self.origin.y + (f64::from(y) + 0.5) * self.cell,
        )
    }

    fn is_blocked(&self, x: i32, y: i32) -> bool {
        self.blocked[(y * self.nx + x) as usize]
    }

    /// The cheapest 8-connected path from `from` to `to`, as cell centres with the exact end
    /// points, smoothed by line of sight through free cells.
    pub fn plan(&self, from: VmasPos, to: VmasPos) -> Vec<VmasPos> {
        if !(from.is_finite() && to.is_finite()) {
            return vec![to];
        }
        let start = self.cell_of(from);
        let goal = self.cell_of(to);
        const STRAIGHT: u32 = 100;
        const DIAGONAL: u32 = 141;
        let octile = |(x, y): &(i32, i32)| {
            let (dx, dy) = ((x - goal.0).unsigned_abs(), (y - goal.1).unsigned_abs());
            STRAIGHT * dx.max(dy) + (DIAGONAL - STRAIGHT) * dx.min(dy)
        };
        let successors = |&(x, y): &(i32, i32)| {
            let mut out = Vec::with_capacity(8);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= self.nx || ny >= self.ny {
                    continue;
                }
                let base = if dx != 0 && dy != 0 {
                    DIAGONAL
                } else {
                    STRAIGHT
                };
                let cost = if self.is_blocked(nx, ny) && (nx, ny) != goal {
                    base * BLOCKED_COST
                } else {
                    base
                };
                out.push(((nx, ny), cost));
            }
            out
        };
        let Some((cells, _)) = astar(&start, successors, octile, |c| *c == goal) else {
            return vec![to];
        };
        let mut raw: Vec<VmasPos> = vec![from];
        raw.extend(
            cells
                .iter()
                .skip(1)
                .take(cells.len().saturating_sub(2))
                .map(|&(x, y)| self.center(x, y)),
        );
        raw.push(to);
        self.smooth(&raw)
    }

    /// Whether the straight segment stays in free cells (sampled at half a cell).
    pub fn line_free(&self, a: VmasPos, b: VmasPos) -> bool {
        let steps = (a.distance(b) / (self.cell * 0.5)).ceil() as usize;
        (1..steps).all(|i| {
            let t = i as f64 / steps as f64;
            let (x, y) = self.cell_of(VmasPos::new(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t));
            !self.is_blocked(x, y)
        })
    }

    fn smooth(&self, raw: &[VmasPos]) -> Vec<VmasPos> {
        let mut out = vec![raw[0]];
        let mut i = 0;
        while i < raw.len() - 1 {
            let mut j = raw.len() - 1;
            while j > i + 1 && !self.line_free(raw[i], raw[j]) {
                j -= 1;
            }
            out.push(raw[j]);
            i = j;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_map_is_a_straight_line() {
        let g = OccupancyGrid::new([-1.0, -1.0, 1.0, 1.0], 0.05, &[]);
        let p = g.plan(VmasPos::new(-0.9, -0.9), VmasPos::new(0.9, 0.8));
        assert_eq!(p, vec![VmasPos::new(-0.9, -0.9), VmasPos::new(0.9, 0.8)]);
    }

    #[test]
    fn goes_around_a_wall_and_stays_out_of_it() {
        let wall: Vec<Keepout> = (0..9)
            .map(|i| Keepout {
                center: VmasPos::new(0.0, -0.8 + 0.15 * f64::from(i)),
                radius: 0.12,
            })
            .collect();
        let g = OccupancyGrid::new([-1.0, -1.0, 1.0, 1.0], 0.04, &wall);
        let p = g.plan(VmasPos::new(-0.5, 0.0), VmasPos::new(0.5, 0.0));
        assert!(p.len() >= 3, "{p:?}");
        for w in p.windows(2) {
            for k in &wall {
                // sample the segment
                for s in 0..=20 {
                    let t = f64::from(s) / 20.0;
                    let q = VmasPos::new(
                        w[0].x + (w[1].x - w[0].x) * t,
                        w[0].y + (w[1].y - w[0].y) * t,
                    );
                    assert!(q.distance(k.center) > k.radius - 0.06, "{q:?} inside {k:?}");
                }
            }
        }
    }

    #[test]
    fn starting_inside_a_keepout_still_finds_a_way_out() {
        let k = [Keepout {
            center: VmasPos::new(0.0, 0.0),
            radius: 0.3,
        }];
        let g = OccupancyGrid::new([-1.0, -1.0, 1.0, 1.0], 0.05, &k);
        let p = g.plan(VmasPos::new(0.05, 0.0), VmasPos::new(0.9, 0.9));
        assert_eq!(p.last(), Some(&VmasPos::new(0.9, 0.9)));
    }
}

//! A* and Information-Gain A* on an 8-connected grid (cell 0.02 units) over the mission bounds,
//! with every obstacle inflated by `uav_radius + α_safe` (cells whose centre lies inside are
//! forbidden; diagonal moves may not cut a forbidden corner). Each UAV plans once, from its
//! start to its goal, and [`Followers`] flies the path at ≤ `v_max`.
//!
//! **A\***: step cost = step length; heuristic = octile distance (admissible and consistent).
//!
//! **Information-Gain A\***: the UAVs plan in fleet order; cells within the sensing radius `r_s`
//! of the paths already planned (and of every start) are *seen*. For a cell `c`,
//! `IG(c) = |unseen cells within r_s of c| / |cells within r_s of c|` ∈ [0, 1], and a step into
//! `c` costs `len·(1 + λ·(1 − IG(c)))` with `λ = 1`. Costs stay ≥ the step length, so the same
//! octile heuristic stays admissible and A* optimal for this cost; a path then prefers ground no
//! earlier UAV will sense, spreading the swarm's coverage at the price of length.

use super::follow::Followers;
use super::{Method, View};
use crate::SimError;
use crate::scenario::Scenario;
use laei_transforms::{VmasPos, VmasVel};
use pathfinding::prelude::astar;

/// Planning cell (units).
pub const CELL: f64 = 0.02;
/// Weight of the information term.
pub const LAMBDA: f64 = 1.0;
/// Integer cost units per cell length.
const UNIT: f64 = 1000.0;

#[derive(Debug, Clone)]
pub struct AstarGrid {
    x0: f64,
    y0: f64,
    nx: i32,
    ny: i32,
    blocked: Vec<bool>,
}

impl AstarGrid {
    pub fn new(scn: &Scenario) -> Self {
        let b = scn.bounds();
        let nx = (((b[2] - b[0]) / CELL).ceil() as i32).max(1);
        let ny = (((b[3] - b[1]) / CELL).ceil() as i32).max(1);
        let mut g = Self {
            x0: b[0],
            y0: b[1],
            nx,
            ny,
            blocked: vec![false; (nx * ny) as usize],
        };
        let keep = scn.uav_radius() + scn.eta().alpha_safe;
        for o in scn.obstacles() {
            for y in 0..ny {
                for x in 0..nx {
                    if g.center((x, y)).distance(o.center) < o.radius + keep {
                        g.blocked[(y * nx + x) as usize] = true;
                    }
                }
            }
        }
        g
    }

    pub fn cell_of(&self, p: VmasPos) -> (i32, i32) {
        let x = ((p.x - self.x0) / CELL).floor() as i32;
        let y = ((p.y - self.y0) / CELL).floor() as i32;
        (x.clamp(0, self.nx - 1), y.clamp(0, self.ny - 1))
    }

    pub fn center(&self, (x, y): (i32, i32)) -> VmasPos {
        VmasPos::new(
            self.x0 + (f64::from(x) + 0.5) * CELL,
            self.y0 + (f64::from(y) + 0.5) * CELL,
        )
    }

    fn idx(&self, (x, y): (i32, i32)) -> usize {
        (y * self.nx + x) as usize
    }

    fn free(&self, c: (i32, i32)) -> bool {
        c.0 >= 0 && c.1 >= 0 && c.0 < self.nx && c.1 < self.ny && !self.blocked[self.idx(c)]
    }

    /// The cheapest path from `from` to `to` where entering cell `c` costs
    /// `len·extra(c)` (`extra ≥ 1`), or the straight line when none exists.
    pub fn plan(
        &self,
        from: VmasPos,
        to: VmasPos,
        extra: &dyn Fn(usize) -> f64,
    ) -> (Vec<VmasPos>, bool) {
        let (s, g) = (self.cell_of(from), self.cell_of(to));
        // The start and goal cells are always usable (a UAV inside a margin can still leave).
        let ok = |c: (i32, i32)| c == s || c == g || self.free(c);
        let h = |c: &(i32, i32)| {
            let dx = (c.0 - g.0).abs();
            let dy = (c.1 - g.1).abs();
            let (lo, hi) = (dx.min(dy), dx.max(dy));
            ((f64::from(lo) * std::f64::consts::SQRT_2 + f64::from(hi - lo)) * UNIT).floor() as u64
        };
        let found = astar(
            &s,
            |&(x, y)| {
                let mut next = Vec::with_capacity(8);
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
                    let c = (x + dx, y + dy);
                    if c.0 < 0 || c.1 < 0 || c.0 >= self.nx || c.1 >= self.ny || !ok(c) {
                        continue;
                    }
                    if dx != 0 && dy != 0 && !(ok((x + dx, y)) && ok((x, y + dy))) {
                        continue;
                    }
                    let len = if dx != 0 && dy != 0 {
                        std::f64::consts::SQRT_2
                    } else {
                        1.0
                    };
                    let cost = (len * extra(self.idx(c)).max(1.0) * UNIT).ceil() as u64;
                    next.push((c, cost));
                }
                next
            },
            h,
            |c| *c == g,
        );
        match found {
            Some((cells, _)) => {
                let mut path = vec![from];
                path.extend(
                    cells
                        .iter()
                        .skip(1)
                        .take(cells.len().saturating_sub(2))
                        .map(|c| self.center(*c)),
                );
                path.push(to);
                (path, true)
            }
            None => (vec![from, to], false),
        }
    }
}

/// Marks cells within `r` of a point.
fn mark_disc(grid: &AstarGrid, seen: &mut [bool], p: VmasPos, r: f64) {
    let k = (r / CELL).ceil() as i32 + 1;
    let (cx, cy) = grid.cell_of(p);
    for y in (cy - k).max(0)..=(cy + k).min(grid.ny - 1) {
        for x in (cx - k).max(0)..=(cx + k).min(grid.nx - 1) {
            if grid.center((x, y)).distance(p) <= r {
                seen[grid.idx((x, y))] = true;
            }
        }
    }
}

/// `1 + λ·(1 − IG(c))` for every cell.
fn information_cost(grid: &AstarGrid, seen: &[bool], r: f64) -> Vec<f64> {
    let k = (r / CELL).ceil() as i32;
    let offsets: Vec<(i32, i32)> = (-k..=k)
        .flat_map(|dy| (-k..=k).map(move |dx| (dx, dy)))
        .filter(|(dx, dy)| f64::from(dx * dx + dy * dy) * CELL * CELL <= r * r)
        .collect();
    let mut out = vec![1.0 + LAMBDA; seen.len()];
    for y in 0..grid.ny {
        for x in 0..grid.nx {
            let (mut total, mut unseen) = (0u32, 0u32);
            for (dx, dy) in &offsets {
                let c = (x + dx, y + dy);
                if c.0 < 0 || c.1 < 0 || c.0 >= grid.nx || c.1 >= grid.ny {
                    continue;
                }
                total += 1;
                if !seen[grid.idx(c)] {
                    unseen += 1;
                }
            }
            let ig = if total > 0 {
                f64::from(unseen) / f64::from(total)
            } else {
                0.0
            };
            out[grid.idx((x, y))] = 1.0 + LAMBDA * (1.0 - ig);
        }
    }
    out
}

#[derive(Debug, Clone)]
pub struct AStar {
    name: &'static str,
    /// Sensing radius for the information gain; `None` is plain A*.
    info_r: Option<f64>,
    followers: Followers,
    goals: Vec<VmasPos>,
    unplanned: usize,
}

impl AStar {
    pub fn new() -> Self {
        Self::with(None, "A*")
    }

    /// Information-Gain A* with sensing radius `r`.
    pub fn information_gain(r: f64) -> Self {
        Self::with(Some(r), "IG-A*")
    }

    fn with(info_r: Option<f64>, name: &'static str) -> Self {
        Self {
            name,
            info_r,
            followers: Followers::default(),
            goals: Vec::new(),
            unplanned: 0,
        }
    }

    pub fn paths(&self) -> Vec<&[VmasPos]> {
        self.followers.paths()
    }
}

impl Default for AStar {
    fn default() -> Self {
        Self::new()
    }
}

impl Method for AStar {
    fn name(&self) -> &str {
        self.name
    }

    fn reset(&mut self, scn: &Scenario) -> Result<(), SimError> {
        let grid = AstarGrid::new(scn);
        self.goals = scn.goals();
        self.unplanned = 0;
        self.followers = Followers::new(scn.eta().v_max, scn.dt());
        let starts = scn.starts();
        let mut seen = vec![false; grid.blocked.len()];
        if let Some(r) = self.info_r {
            for s in &starts {
                mark_disc(&grid, &mut seen, *s, r);
            }
        }
        for (s, g) in starts.iter().zip(&self.goals) {
            let (path, ok) = match self.info_r {
                None => grid.plan(*s, *g, &|_| 1.0),
                Some(r) => {
                    let cost = information_cost(&grid, &seen, r);
                    let planned = grid.plan(*s, *g, &|c| cost[c]);
                    for p in &planned.0 {
                        mark_disc(&grid, &mut seen, *p, r);
                    }
                    planned
                }
            };
            if !ok {
                self.unplanned += 1;
            }
            self.followers.push(path);
        }
        Ok(())
    }

    fn command(&mut self, view: &View<'_>, out: &mut [VmasVel]) -> Result<(), SimError> {
        self.followers.command(view, out);
        Ok(())
    }

    fn goals(&self) -> Vec<VmasPos> {
        self.goals.clone()
    }

    fn notes(&self) -> Vec<String> {
        if self.unplanned > 0 {
            vec![format!(
                "{} UAV(s) had no grid path and flew straight",
                self.unplanned
            )]
        } else {
            Vec::new()
        }
    }
}

//! Following a planned polyline (A*, IG-A*, GWO): pure pursuit of the point `lookahead` ahead
//! along the path from the closest point reached so far, at ≤ `v_max`, stopping on the goal.
//! The followers plan around the static world only; they do not avoid each other (as the
//! paper's planner baselines).

use super::seek;
use laei_transforms::VmasPos;

#[derive(Debug, Clone, Default)]
pub struct Follower {
    path: Vec<VmasPos>,
    /// Arc length of each vertex.
    arc: Vec<f64>,
    /// Progress along the path (arc length), never decreasing.
    progress: f64,
}

/// Look-ahead distance (units): about two cells of the planning grid, a third of `α_safe`.
pub const LOOKAHEAD: f64 = 0.06;

impl Follower {
    pub fn new(path: Vec<VmasPos>) -> Self {
        let mut arc = Vec::with_capacity(path.len());
        let mut s = 0.0;
        for (k, p) in path.iter().enumerate() {
            if k > 0 {
                s += path[k - 1].distance(*p);
            }
            arc.push(s);
        }
        Self {
            path,
            arc,
            progress: 0.0,
        }
    }

    pub fn path(&self) -> &[VmasPos] {
        &self.path
    }

    pub fn length(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    fn point_at(&self, s: f64) -> Option<VmasPos> {
        let last = self.path.last().copied()?;
        let k = self.arc.partition_point(|a| *a <= s);
        if k == 0 {
            return self.path.first().copied();
        }
        if k >= self.path.len() {
            return Some(last);
        }
        let (a, b) = (self.path[k - 1], self.path[k]);
        let seg = self.arc[k] - self.arc[k - 1];
        let t = if seg > 1e-12 {
            (s - self.arc[k - 1]) / seg
        } else {
            0.0
        };
        Some(VmasPos::new(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t))
    }

    /// Advances the progress to the closest path point within reach of `pos`, then returns the
    /// velocity toward the look-ahead point.
    pub fn command(&mut self, pos: VmasPos, v_max: f64, dt: f64) -> laei_transforms::VmasVel {
        let Some(goal) = self.path.last().copied() else {
            return laei_transforms::VmasVel::ZERO;
        };
        // Search forward a little for the closest point (never backward).
        let window = 4.0 * LOOKAHEAD;
        let mut best = (f64::INFINITY, self.progress);
        let steps = 16;
        for k in 0..=steps {
            let s = (self.progress + window * f64::from(k) / f64::from(steps)).min(self.length());
            if let Some(p) = self.point_at(s) {
                let d = p.distance(pos);
                if d < best.0 {
                    best = (d, s);
                }
            }
        }
        self.progress = best.1;
        let target = if self.length() - self.progress <= LOOKAHEAD {
            goal
        } else {
            self.point_at(self.progress + LOOKAHEAD).unwrap_or(goal)
        };
        let v = seek(pos, target, v_max, dt);
        if target == goal {
            v
        } else {
            // Cruise at v_max between vertices; slow down only at the goal.
            let n = v.norm();
            if n > 1e-12 { v * (v_max / n) } else { v }
        }
    }
}

/// One [`Follower`] per UAV, at the scenario's `v_max`: what the planner methods fly.
#[derive(Debug, Clone, Default)]
pub struct Followers {
    pub followers: Vec<Follower>,
    pub v_max: f64,
    pub dt: f64,
}

impl Followers {
    pub fn new(v_max: f64, dt: f64) -> Self {
        Self {
            followers: Vec::new(),
            v_max,
            dt,
        }
    }

    pub fn push(&mut self, path: Vec<VmasPos>) {
        self.followers.push(Follower::new(path));
    }

    pub fn paths(&self) -> Vec<&[VmasPos]> {
        self.followers.iter().map(Follower::path).collect()
    }

    /// Every UAV's velocity toward its path.
    pub fn command(&mut self, view: &super::View<'_>, out: &mut [laei_transforms::VmasVel]) {
        for (i, f) in self.followers.iter_mut().enumerate() {
            if let (Some(b), Some(o)) = (view.bodies.get(i), out.get_mut(i)) {
                *o = f.command(b.pos, self.v_max, self.dt);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_a_corner_and_stops_on_the_goal() {
        let mut f = Follower::new(vec![
            VmasPos::new(0.0, 0.0),
            VmasPos::new(1.0, 0.0),
            VmasPos::new(1.0, 1.0),
        ]);
        assert!((f.length() - 2.0).abs() < 1e-12);
        let mut p = VmasPos::new(0.0, 0.0);
        for _ in 0..200 {
            let v = f.command(p, 0.3, 0.1);
            assert!(v.norm() <= 0.3 + 1e-9);
            p = p.advanced(v, 0.1);
        }
        assert!(p.distance(VmasPos::new(1.0, 1.0)) < 0.01, "{p:?}");
    }
}

//! Grey Wolf Optimizer (Mirjalili, Mirjalili & Lewis, "Grey Wolf Optimizer", Adv. Eng. Softw.
//! 69, 2014) over each UAV's path: `K` = 4 free waypoints between its start and goal (a
//! `2K`-dimensional position per wolf, inside the mission bounds), each UAV on its own.
//!
//! Fitness (lower is better): path length + `W`·∫ intrusion, the integral along the path of
//! `max(0, r_o + uav_radius + α_safe − |p − c_o|)` over the obstacles, sampled every 0.03 units,
//! with `W` = 100.
//!
//! The pack (30 wolves) starts uniform in the bounds, as in the paper. Each of 200 iterations,
//! with `a` falling linearly from 2 to 0 and `α, β, δ` the three best wolves so far, every
//! coordinate of every wolf moves to `(X₁ + X₂ + X₃)/3` where `X_k = X_leader − A·|C·X_leader − X|`,
//! `A = 2a·r₁ − a`, `C = 2·r₂`, `r₁, r₂ ~ U(0, 1)` drawn per coordinate; positions are clamped
//! to the bounds. The best wolf seen is flown by [`Followers`] at ≤ `v_max`. The random stream is
//! ChaCha8 seeded from the scenario seed and the UAV index, so runs repeat exactly.

use super::follow::Followers;
use super::{Method, View};
use crate::SimError;
use crate::scenario::Scenario;
use laei_policy::observation::Disc;
use laei_transforms::{VmasPos, VmasVel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const WAYPOINTS: usize = 4;
pub const WOLVES: usize = 30;
pub const ITERATIONS: usize = 200;
pub const PENALTY: f64 = 100.0;
const SAMPLE: f64 = 0.03;

#[derive(Debug, Clone, Default)]
pub struct Gwo {
    followers: Followers,
    goals: Vec<VmasPos>,
    intruding: usize,
}

impl Gwo {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn paths(&self) -> Vec<&[VmasPos]> {
        self.followers.paths()
    }
}

fn path_of(start: VmasPos, goal: VmasPos, x: &[f64]) -> Vec<VmasPos> {
    let mut p = Vec::with_capacity(WAYPOINTS + 2);
    p.push(start);
    p.extend(x.chunks_exact(2).map(|c| VmasPos::new(c[0], c[1])));
    p.push(goal);
    p
}

/// (length, intrusion integral).
fn evaluate(path: &[VmasPos], obstacles: &[Disc], keep: f64) -> (f64, f64) {
    let mut len = 0.0;
    let mut intrusion = 0.0;
    for w in path.windows(2) {
        let d = w[0].distance(w[1]);
        len += d;
        let n = (d / SAMPLE).ceil().max(1.0) as usize;
        let ds = d / n as f64;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64;
            let p = VmasPos::new(
                w[0].x + (w[1].x - w[0].x) * t,
                w[0].y + (w[1].y - w[0].y) * t,
            );
            for o in obstacles {
                let depth = o.radius + keep - p.distance(o.center);
                if depth > 0.0 {
                    intrusion += depth * ds;
                }
            }
        }
    }
    (len, intrusion)
}

/// The best waypoint vector found and its (length, intrusion).
pub fn optimise(
    start: VmasPos,
    goal: VmasPos,
    obstacles: &[Disc],
    keep: f64,
    bounds: [f64; 4],
    rng: &mut ChaCha8Rng,
) -> (Vec<f64>, (f64, f64)) {
    let dim = 2 * WAYPOINTS;
    let lo = |d: usize| {
        if d.is_multiple_of(2) {
            bounds[0]
        } else {
            bounds[1]
        }
    };
    let hi = |d: usize| {
        if d.is_multiple_of(2) {
            bounds[2]
        } else {
            bounds[3]
        }
    };
    let fitness = |x: &[f64]| {
        let (l, i) = evaluate(&path_of(start, goal, x), obstacles, keep);
        (l + PENALTY * i, (l, i))
    };
    let mut wolves: Vec<Vec<f64>> = (0..WOLVES)
        .map(|_| (0..dim).map(|d| rng.gen_range(lo(d)..hi(d))).collect())
        .collect();
    // Leaders: (fitness, position, parts).
    let mut leaders: Vec<(f64, Vec<f64>, (f64, f64))> = Vec::with_capacity(3);
    let rank = |wolves: &[Vec<f64>], leaders: &mut Vec<(f64, Vec<f64>, (f64, f64))>| {
        for w in wolves {
            let (f, parts) = fitness(w);
            if leaders.iter().any(|l| l.1 == *w) {
                continue;
            }
            leaders.push((f, w.clone(), parts));
            leaders.sort_by(|a, b| a.0.total_cmp(&b.0));
            leaders.truncate(3);
        }
    };
    rank(&wolves, &mut leaders);
    for it in 0..ITERATIONS {
        let a = 2.0 - 2.0 * it as f64 / ITERATIONS as f64;
        for w in &mut wolves {
            for d in 0..dim {
                let mut sum = 0.0;
                for l in leaders.iter().map(|l| &l.1) {
                    let r1: f64 = rng.r#gen();
                    let r2: f64 = rng.r#gen();
                    let big_a = 2.0 * a * r1 - a;
                    let c = 2.0 * r2;
                    let dist = (c * l[d] - w[d]).abs();
                    sum += l[d] - big_a * dist;
                }
                w[d] = (sum / leaders.len().max(1) as f64).clamp(lo(d), hi(d));
            }
        }
        rank(&wolves, &mut leaders);
    }
    match leaders.into_iter().next() {
        Some((_, x, parts)) => (x, parts),
        None => {
            let x: Vec<f64> = (1..=WAYPOINTS)
                .flat_map(|k| {
                    let t = k as f64 / (WAYPOINTS + 1) as f64;
                    [
                        start.x + (goal.x - start.x) * t,
                        start.y + (goal.y - start.y) * t,
                    ]
                })
                .collect();
            let parts = evaluate(&path_of(start, goal, &x), obstacles, keep);
            (x, parts)
        }
    }
}

impl Method for Gwo {
    fn name(&self) -> &str {
        "GWO"
    }

    fn reset(&mut self, scn: &Scenario) -> Result<(), SimError> {
        let eta = scn.eta();
        self.goals = scn.goals();
        self.intruding = 0;
        self.followers = Followers::new(eta.v_max, scn.dt());
        let obstacles = scn.obstacles();
        let keep = scn.uav_radius() + eta.alpha_safe;
        for (i, (s, g)) in scn.starts().iter().zip(&self.goals).enumerate() {
            let seed = scn.seed.unwrap_or(0).wrapping_mul(1_000_003) ^ (i as u64 + 1);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (x, (_, intrusion)) = optimise(*s, *g, &obstacles, keep, scn.bounds(), &mut rng);
            if intrusion > 1e-4 {
                self.intruding += 1;
            }
            self.followers.push(path_of(*s, *g, &x));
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
        if self.intruding > 0 {
            vec![format!(
                "{} GWO path(s) still cut an obstacle margin",
                self.intruding
            )]
        } else {
            Vec::new()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gwo_finds_a_path_around_an_obstacle_in_the_way() {
        let obstacles = [Disc {
            center: VmasPos::new(0.0, 0.0),
            radius: 0.2,
        }];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (s, g) = (VmasPos::new(-1.0, 0.0), VmasPos::new(1.0, 0.0));
        let (_, (len, intrusion)) =
            optimise(s, g, &obstacles, 0.2, [-1.5, -1.5, 1.5, 1.5], &mut rng);
        assert!(intrusion < 1e-4, "{intrusion}");
        // Around a 0.4-radius keep-out: the detour costs a few tenths, not a wander.
        assert!(len > 2.0 && len < 2.6, "{len}");
    }
}

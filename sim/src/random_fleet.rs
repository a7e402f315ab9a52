//! Random scenarios of the paper's kind, from a seed: the base fleet's UAVs, links, transform and
//! tuning, with new obstacles (as many as the base has), starts on the west edge and goals on the
//! east edge, at least 1.5·(uav_radius + α_safe) apart and farther than `uav_radius + α_safe` from
//! every obstacle surface. Every gap between obstacles stays passable at the base's `α_safe`, so a
//! failure is the controller's, not the map's.

use laei_config::{Fleet, Obstacle};
use laei_transforms::VmasPos;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The base fleet with a layout drawn from `seed`.
pub fn random_fleet(base: &Fleet, seed: u64) -> Fleet {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = base.clone();
    f.mission.name = format!("{}-seed-{seed}", base.mission.name);
    let [x0, y0, x1, y1] = base.mission.bounds;
    let (w, h) = (x1 - x0, y1 - y0);
    let r_uav = base.mission.uav_radius;
    let keep = r_uav + base.guidance.alpha_safe;
    // Obstacles in the middle 60 % of the width; gaps between surfaces wider than two keep-outs.
    let mut obstacles: Vec<Obstacle> = Vec::new();
    let mut tries = 0;
    while obstacles.len() < base.obstacles.len().max(1) && tries < 10_000 {
        tries += 1;
        let c = [
            rng.gen_range(x0 + 0.2 * w..x1 - 0.2 * w),
            rng.gen_range(y0 + 0.1 * h..y1 - 0.1 * h),
        ];
        let r = rng.gen_range(0.08..0.15);
        let clear = obstacles.iter().all(|o| {
            VmasPos::new(o.center[0], o.center[1]).distance(VmasPos::new(c[0], c[1])) - o.radius - r
                > 2.0 * keep + 0.05
        });
        if clear {
            obstacles.push(Obstacle {
                center: c,
                radius: r,
            });
        }
    }
    let n = base.uavs.len();
    let edge = |rng: &mut ChaCha8Rng, lo: f64, hi: f64, taken: &[VmasPos]| {
        let mut p = VmasPos::new(lo, y0);
        for _ in 0..10_000 {
            p = VmasPos::new(
                rng.gen_range(lo..hi),
                rng.gen_range(y0 + 0.1 * h..y1 - 0.1 * h),
            );
            let spaced = taken.iter().all(|q| q.distance(p) > 1.5 * keep);
            // Reachable: outside every obstacle's safety margin, with room to spare.
            let reachable = obstacles
                .iter()
                .all(|o| VmasPos::new(o.center[0], o.center[1]).distance(p) - o.radius > keep);
            if spaced && reachable {
                break;
            }
        }
        p
    };
    let mut starts = Vec::with_capacity(n);
    let mut goals = Vec::with_capacity(n);
    for _ in 0..n {
        let s = edge(&mut rng, x0 + 0.05 * w, x0 + 0.15 * w, &starts);
        starts.push(s);
        let g = edge(&mut rng, x1 - 0.15 * w, x1 - 0.05 * w, &goals);
        goals.push(g);
    }
    for (u, (s, g)) in f.uavs.iter_mut().zip(starts.iter().zip(&goals)) {
        u.start = [s.x, s.y];
        u.goal = [g.x, g.y];
    }
    f.obstacles = obstacles;
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Fleet {
        Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
            .expect("fleet.toml")
    }

    #[test]
    fn every_seed_gives_a_valid_fleet_of_the_same_kind() {
        let b = base();
        for seed in 0..200 {
            let f = random_fleet(&b, seed);
            f.validate().unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            assert_eq!(f.uavs.len(), 5);
            assert_eq!(f.obstacles.len(), 8, "seed {seed}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_fleet() {
        let b = base();
        assert_eq!(random_fleet(&b, 7), random_fleet(&b, 7));
        assert_ne!(random_fleet(&b, 7), random_fleet(&b, 8));
    }
}

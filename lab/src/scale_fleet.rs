//! The fleets `laei scale` flies: N UAVs of the canonical kind (the base fleet's tuning, links and
//! transform), in an arena that grows with N so the density of UAVs and of obstacles stays the
//! canonical scenario's (5 UAVs and 8 obstacles on 3 × 3 units).
//!
//! Starts sit on a staggered lattice on the west edge, goals on the same lattice mirrored to the
//! east edge and shuffled by the seed (so paths cross, as in the canonical file, and the
//! supervisor's pairwise exchange has work). Obstacles fill the middle 60 % of the width with
//! every gap passable at `α_safe`, as `laei_sim::random_fleet::random_fleet` draws them.

use laei_config::{Fleet, Obstacle, Uav};
use laei_transforms::VmasPos;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The most UAVs a generated fleet may have: ids 1..=N must stay below the supervisors' 250/251.
pub const MAX_UAVS: usize = 200;

/// Canonical density: this many UAVs …
const BASE_UAVS: f64 = 5.0;
/// … and obstacles on a square arena of this side (VMAS units).
const BASE_OBSTACLES: f64 = 8.0;
const BASE_SIDE: f64 = 3.0;
/// Starts (and goals) of one column at least this far apart in y …
const ROW_SPACING: f64 = 0.5;
/// … and columns this far apart in x, neighbouring ones shifted by half a row.
const COL_SPACING: f64 = 0.35;

/// Why a fleet cannot be generated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GenError(pub String);

impl std::fmt::Display for GenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for GenError {}

/// The arena's side for `n` UAVs: the canonical 3 units, times √(n/5) from 5 UAVs up.
pub fn side_for(n: usize) -> f64 {
    BASE_SIDE * (n as f64 / BASE_UAVS).max(1.0).sqrt()
}

/// `n` UAVs of `base`'s kind, laid out from `seed`.
pub fn scale_fleet(base: &Fleet, n: usize, seed: u64) -> Result<Fleet, GenError> {
    if n == 0 || n > MAX_UAVS {
        return Err(GenError(format!("{n} UAVs: must be 1..={MAX_UAVS}")));
    }
    let template = base
        .uavs
        .first()
        .ok_or_else(|| GenError("the base fleet has no [[uav]]".into()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let side = side_for(n);
    let s = side / BASE_SIDE;
    let half = side / 2.0;
    let (x0, y0, x1, y1) = (-half, -half, half, half);
    let (w, h) = (side, side);
    let keep = base.mission.uav_radius + base.guidance.alpha_safe;

    // The lattice: as few columns as fit n at ≥ ROW_SPACING, rows spread over 80 % of the height.
    let span = 0.8 * h;
    let rows_max = (span / ROW_SPACING).floor() as usize + 1;
    let cols = n.div_ceil(rows_max.max(1));
    let rows = n.div_ceil(cols);
    let dy = if rows > 1 {
        span / (rows - 1) as f64
    } else {
        0.0
    };
    let west = x0 + 0.1 * w;
    let mut starts = Vec::with_capacity(n);
    for i in 0..n {
        let (c, r) = (i / rows, i % rows);
        // Neighbouring columns are half a row apart, so no UAV starts right behind another.
        let shift = match (cols > 1, c % 2) {
            (false, _) => 0.0,
            (true, 0) => -dy / 4.0,
            (true, _) => dy / 4.0,
        };
        let y = y0 + 0.1 * h + r as f64 * dy + shift;
        starts.push(VmasPos::new(west + c as f64 * COL_SPACING, y));
    }
    let mut goals: Vec<VmasPos> = starts.iter().map(|p| VmasPos::new(-p.x, p.y)).collect();
    goals.shuffle(&mut rng);
    let pads: Vec<VmasPos> = starts.iter().chain(&goals).copied().collect();

    let want = (BASE_OBSTACLES * s * s).round() as usize;
    let mut obstacles: Vec<Obstacle> = Vec::with_capacity(want);
    let mut tries = 0;
    while obstacles.len() < want && tries < 20_000 * want.max(1) {
        tries += 1;
        let c = VmasPos::new(
            rng.gen_range(x0 + 0.2 * w..x1 - 0.2 * w),
            rng.gen_range(y0 + 0.1 * h..y1 - 0.1 * h),
        );
        let r = rng.gen_range(0.08..0.15);
        let gaps = obstacles.iter().all(|o| {
            VmasPos::new(o.center[0], o.center[1]).distance(c) - o.radius - r > 2.0 * keep + 0.05
        });
        let pads_clear = pads.iter().all(|p| p.distance(c) - r > keep + 0.05);
        if gaps && pads_clear {
            obstacles.push(Obstacle {
                center: [c.x, c.y],
                radius: r,
            });
        }
    }

    let mut f = base.clone();
    f.mission.name = format!("laei-scale-{n}");
    f.mission.bounds = [x0, y0, x1, y1];
    f.mission.timeout_s = base.mission.timeout_s * s;
    f.uavs = starts
        .iter()
        .zip(&goals)
        .enumerate()
        .map(|(i, (st, g))| Uav {
            id: i as u32 + 1,
            sysid: None,
            px4: format!("udpin:0.0.0.0:{}", 14540 + i),
            swarm: template.swarm.clone(),
            start: [st.x, st.y],
            goal: [g.x, g.y],
        })
        .collect();
    f.obstacles = obstacles;
    f.mothership.primary_sysid = 250;
    f.mothership.backup_sysid = 251;
    f.validate()
        .map_err(|e| GenError(format!("{n} UAVs: the generated fleet is invalid: {e}")))?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn base() -> Fleet {
        Fleet::load(
            &std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("fleet.toml"),
        )
        .expect("fleet.toml")
    }

    fn check(f: &Fleet, n: usize) -> Result<(), String> {
        let keep = f.mission.uav_radius + f.guidance.alpha_safe;
        if f.uavs.len() != n {
            return Err(format!("{} UAVs, wanted {n}", f.uavs.len()));
        }
        let [x0, y0, x1, y1] = f.mission.bounds;
        let inside = |p: [f64; 2]| p[0] > x0 && p[0] < x1 && p[1] > y0 && p[1] < y1;
        let p = |a: [f64; 2]| VmasPos::new(a[0], a[1]);
        for (i, u) in f.uavs.iter().enumerate() {
            if !inside(u.start) || !inside(u.goal) {
                return Err(format!("UAV {} leaves the arena", u.id));
            }
            for v in &f.uavs[i + 1..] {
                if p(u.start).distance(p(v.start)) < 1.5 * keep {
                    return Err(format!("starts of {} and {} overlap", u.id, v.id));
                }
                if p(u.goal).distance(p(v.goal)) < 1.5 * keep {
                    return Err(format!("goals of {} and {} overlap", u.id, v.id));
                }
            }
            for o in &f.obstacles {
                let c = p(o.center);
                if c.distance(p(u.start)) - o.radius <= keep
                    || c.distance(p(u.goal)) - o.radius <= keep
                {
                    return Err(format!("UAV {}'s start or goal is in an obstacle", u.id));
                }
            }
        }
        for (i, a) in f.obstacles.iter().enumerate() {
            for b in &f.obstacles[i + 1..] {
                let gap = p(a.center).distance(p(b.center)) - a.radius - b.radius;
                if gap <= 2.0 * keep {
                    return Err(format!("obstacle gap {gap:.3} is impassable"));
                }
            }
        }
        Ok(())
    }

    #[test]
    fn the_measured_sizes_give_the_canonical_density() {
        let b = base();
        for n in [5, 20, 50] {
            let f = scale_fleet(&b, n, 1).expect("fleet");
            check(&f, n).expect("layout");
            let [x0, y0, x1, y1] = f.mission.bounds;
            let per_uav = (x1 - x0) * (y1 - y0) / n as f64;
            assert!((per_uav - 9.0 / 5.0).abs() < 1e-9, "{n}: {per_uav}");
            // As many obstacles as the canonical density asks for, or nearly: at N = 50 the
            // margins around 100 pads leave room for 71 of 80.
            let want = 8.0 * n as f64 / 5.0;
            let got = f.obstacles.len() as f64;
            assert!(got <= want && got >= 0.85 * want, "{n}: {got} of {want}");
        }
    }

    #[test]
    fn too_many_or_no_uavs_is_an_error_not_a_clash() {
        let b = base();
        assert!(scale_fleet(&b, 0, 1).is_err());
        assert!(scale_fleet(&b, MAX_UAVS + 1, 1).is_err());
    }

    proptest! {
        // Small fleets: a crowded arena makes the obstacle sampling slow in a debug build; N = 50
        // is checked above.
        #![proptest_config(ProptestConfig::with_cases(16))]
        #[test]
        fn every_generated_fleet_validates_with_separate_pads(n in 1usize..=30, seed in any::<u64>()) {
            let f = scale_fleet(&base(), n, seed).map_err(|e| TestCaseError::fail(e.0))?;
            check(&f, n).map_err(TestCaseError::fail)?;
        }
    }
}

//! The coverage ratio of paper §3.2.3 and the candidate points it is measured on.
//!
//! `Coverage(P, D, r) = |{p ∈ P : min_{d∈D} |p − d| ≤ r}| / |P|`: the share of candidate points
//! within the sensing radius `r` of some goal. [`coverage`] tests small goal sets in a loop and
//! buckets larger ones in a dense grid (a point scans only the cells its disc's chords reach, a
//! superset of every goal within `r` even under rounding); the "within `r`" test decides from the
//! squared distance unless that is within 10⁻⁹ of `r²`, where it uses `hypot`. So it agrees
//! exactly with [`coverage_brute_force`], which tests every pair with `distance(p, d) <= r`.
//!
//! # Candidate points
//! The paper samples "candidate points around the original goal region". Here that region is the
//! **union of the sensing discs of the original goals** `⋃_{d∈D} B(d, r)`, so that the original
//! goals cover all of it (`Coverage(P, D, r) = 1`) and losing a UAV shows as a coverage drop
//! (Table 1: 83.12 % before, 85.76 % after re-optimisation). [`CandidateSampling`] chooses how:
//!
//! * [`CandidateSampling::UniformInDiscs`] (default): `count` points uniform over the union. Exact
//!   sampler: pick a disc uniformly, a point uniformly inside it, keep it with probability `1/m`
//!   where `m` is the number of discs containing it (so overlaps are not over-weighted).
//! * [`CandidateSampling::Grid`]: the square lattice of the given `spacing`, anchored at the lower
//!   left corner of the goals' bounding box inflated by `r`, keeping the lattice points inside the
//!   union. Deterministic, no randomness used.

use crate::grid::{PointGrid, Radius, bbox};
pub(crate) use crate::tracker::CoverTracker;
use crate::{MothershipError, Result, check_finite, check_positive};
use laei_transforms::VmasPos;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Up to this many goals, point–goal tests are a plain loop; beyond it the goals are bucketed.
const SMALL_GOAL_SET: usize = 16;
/// Upper bound on lattice points [`CandidateSampling::Grid`] may generate.
pub const MAX_GRID_POINTS: usize = 4_000_000;

/// Number of `goals` within `r` of `p` (exactly `p.distance(g) <= r`), by a loop for small goal
/// sets and through `grid` (bucketed goals, cell `r / 2`) otherwise.
fn goals_within(p: VmasPos, goals: &[VmasPos], grid: Option<&PointGrid>, rad: &Radius) -> usize {
    match grid {
        None => {
            // Branch-free from the squared distances; exactly only when one is undecided.
            let (mut m, mut undecided) = (0, false);
            for g in goals {
                let (dx, dy) = (p.x - g.x, p.y - g.y);
                let (sure_in, ambiguous) = rad.classify(dx * dx + dy * dy);
                m += usize::from(sure_in);
                undecided |= ambiguous;
            }
            if undecided {
                goals.iter().filter(|g| rad.within(p, **g)).count()
            } else {
                m
            }
        }
        Some(grid) => {
            let mut m = 0;
            grid.for_each_run(p, rad.r(), |run| {
                m += grid.pts()[run]
                    .iter()
                    .filter(|g| rad.within(p, **g))
                    .count();
            });
            m
        }
    }
}

/// The goal grid for [`goals_within`], `None` for small goal sets.
fn goal_grid(goals: &[VmasPos], r: f64) -> Option<PointGrid> {
    (goals.len() > SMALL_GOAL_SET).then(|| PointGrid::new(goals, r / 2.0, None))
}

/// The input checks of [`coverage`], in its order.
pub(crate) fn validate(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<()> {
    check_positive("r", r)?;
    check_finite("points", points)?;
    check_finite("goals", goals)?;
    if points.is_empty() {
        return Err(MothershipError::Empty("candidate points"));
    }
    Ok(())
}

/// `Coverage(P, D, r)` in `[0, 1]` (§3.2.3). `points` must be non-empty; no goals cover
/// nothing (0). Equal to [`coverage_brute_force`] exactly.
pub fn coverage(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<f64> {
    validate(points, goals, r)?;
    let rad = Radius::new(r);
    let grid = goal_grid(goals, r);
    let covered = points
        .iter()
        .filter(|p| {
            let (p, grid) = (**p, grid.as_ref());
            match grid {
                None => goals.iter().any(|g| rad.within(p, *g)),
                Some(_) => goals_within(p, goals, grid, &rad) > 0,
            }
        })
        .count();
    Ok(covered as f64 / points.len() as f64)
}

/// The same ratio by testing every point against every goal (reference for tests).
pub fn coverage_brute_force(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<f64> {
    validate(points, goals, r)?;
    let covered = points
        .iter()
        .filter(|p| goals.iter().any(|g| p.distance(*g) <= r))
        .count();
    Ok(covered as f64 / points.len() as f64)
}

/// How [`candidate_points`] samples the region `⋃ B(d, r)` around the original goals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CandidateSampling {
    /// `count ≥ 1` points uniform over the union of the sensing discs.
    UniformInDiscs { count: usize },
    /// The lattice points of spacing `spacing > 0` inside the union (at most [`MAX_GRID_POINTS`]
    /// lattice points in the inflated bounding box).
    Grid { spacing: f64 },
}

impl Default for CandidateSampling {
    fn default() -> Self {
        Self::UniformInDiscs { count: 2000 }
    }
}

/// Candidate points `P` around `goals` (the original goal set `D`, non-empty) for sensing radius
/// `r`; see the module docs. The rng is used only by [`CandidateSampling::UniformInDiscs`].
pub fn candidate_points(
    goals: &[VmasPos],
    r: f64,
    sampling: CandidateSampling,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<VmasPos>> {
    check_positive("r", r)?;
    check_finite("goals", goals)?;
    if goals.is_empty() {
        return Err(MothershipError::Empty("goals"));
    }
    let rad = Radius::new(r);
    let grid = goal_grid(goals, r);
    let within = |p: VmasPos| goals_within(p, goals, grid.as_ref(), &rad);
    match sampling {
        CandidateSampling::UniformInDiscs { count } => {
            if count == 0 {
                return Err(MothershipError::InvalidParameter {
                    name: "count",
                    value: 0.0,
                    reason: "must be ≥ 1",
                });
            }
            let mut out = Vec::with_capacity(count);
            // Each attempt is kept with probability ≥ 1/|D|, so this ends after ~|D|·count tries.
            while out.len() < count {
                let d = goals[rng.gen_range(0..goals.len())];
                let rho = r * rng.r#gen::<f64>().sqrt();
                let th = rng.gen_range(0.0..std::f64::consts::TAU);
                let p = VmasPos::new(d.x + rho * th.cos(), d.y + rho * th.sin());
                let m = within(p).max(1);
                if m == 1 || rng.gen_range(0..m) == 0 {
                    out.push(p);
                }
            }
            Ok(out)
        }
        CandidateSampling::Grid { spacing } => {
            check_positive("spacing", spacing)?;
            let (lo, hi) = bbox(goals);
            let (lo, hi) = (
                VmasPos::new(lo.x - r, lo.y - r),
                VmasPos::new(hi.x + r, hi.y + r),
            );
            let nx = ((hi.x - lo.x) / spacing).floor() + 1.0;
            let ny = ((hi.y - lo.y) / spacing).floor() + 1.0;
            if (nx * ny).partial_cmp(&(MAX_GRID_POINTS as f64)) != Some(std::cmp::Ordering::Less) {
                return Err(MothershipError::InvalidParameter {
                    name: "spacing",
                    value: spacing,
                    reason: "too fine: more than MAX_GRID_POINTS lattice points",
                });
            }
            let (nx, ny) = (nx as usize, ny as usize);
            let mut out = Vec::new();
            for iy in 0..ny {
                for ix in 0..nx {
                    let p = VmasPos::new(lo.x + ix as f64 * spacing, lo.y + iy as f64 * spacing);
                    if within(p) > 0 {
                        out.push(p);
                    }
                }
            }
            if out.is_empty() {
                return Err(MothershipError::Empty("candidate lattice points"));
            }
            Ok(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;

    fn pos(s: f64) -> impl Strategy<Value = VmasPos> {
        (-s..s, -s..s).prop_map(|(x, y)| VmasPos::new(x, y))
    }

    #[test]
    fn simple_counts() {
        let pts = [
            VmasPos::new(0.0, 0.0),
            VmasPos::new(1.0, 0.0),
            VmasPos::new(3.0, 0.0),
        ];
        let g = [VmasPos::new(0.5, 0.0)];
        assert_eq!(coverage(&pts, &g, 0.5).expect("ok"), 2.0 / 3.0);
        assert_eq!(coverage(&pts, &[], 0.5).expect("ok"), 0.0);
        assert!(coverage(&[], &g, 0.5).is_err());
        for r in [0.0, -1.0, f64::NAN] {
            assert!(coverage(&pts, &g, r).is_err());
        }
        assert!(coverage(&pts, &[VmasPos::new(f64::NAN, 0.0)], 1.0).is_err());
    }

    #[test]
    fn candidates_lie_in_the_union_and_are_fully_covered() {
        let goals = [
            VmasPos::new(0.0, 0.0),
            VmasPos::new(0.5, 0.0),
            VmasPos::new(3.0, 3.0),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for s in [
            CandidateSampling::UniformInDiscs { count: 3000 },
            CandidateSampling::Grid { spacing: 0.05 },
        ] {
            let p = candidate_points(&goals, 0.4, s, &mut rng).expect("ok");
            assert!(!p.is_empty());
            assert_eq!(coverage(&p, &goals, 0.4).expect("ok"), 1.0);
        }
        // Uniform over the union: the isolated disc holds ≈ its area share of the points.
        let p = candidate_points(
            &goals,
            0.4,
            CandidateSampling::UniformInDiscs { count: 20000 },
            &mut rng,
        )
        .expect("ok");
        let lone = p.iter().filter(|q| q.distance(goals[2]) <= 0.4).count() as f64 / p.len() as f64;
        // Two discs of radius 0.4 at distance 0.5: union area ≈ 0.8748; the lone disc 0.5027.
        let expect = 0.502_65 / (0.502_65 + 0.874_82);
        assert!(
            (lone - expect).abs() < 0.02,
            "lone share {lone} vs {expect}"
        );
        assert!(candidate_points(&[], 0.4, CandidateSampling::default(), &mut rng).is_err());
        assert!(
            candidate_points(
                &goals,
                0.4,
                CandidateSampling::Grid { spacing: 1e-6 },
                &mut rng
            )
            .is_err()
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn coverage_equals_brute_force(
            points in prop::collection::vec(pos(5.0), 1..400),
            goals in prop::collection::vec(pos(5.0), 0..40),
            r in 0.05..3.0f64,
        ) {
            let fast = coverage(&points, &goals, r).expect("ok");
            let slow = coverage_brute_force(&points, &goals, r).expect("ok");
            prop_assert_eq!(fast, slow);
            let t = CoverTracker::new(&points, &goals, r);
            prop_assert_eq!(t.ratio(), slow);
        }

        #[test]
        fn goals_within_counts_exactly(
            p in pos(3.0),
            goals in prop::collection::vec(pos(3.0), 0..40),
            r in 0.05..3.0f64,
        ) {
            let rad = Radius::new(r);
            let plain = goals.iter().filter(|g| p.distance(**g) <= r).count();
            prop_assert_eq!(goals_within(p, &goals, None, &rad), plain);
            let grid = PointGrid::new(&goals, r / 2.0, None);
            if !goals.is_empty() {
                prop_assert_eq!(goals_within(p, &goals, Some(&grid), &rad), plain);
            }
        }

        #[test]
        fn tracker_delta_matches_recount(
            points in prop::collection::vec(pos(3.0), 1..300),
            mut goals in prop::collection::vec(pos(3.0), 1..10),
            moves in prop::collection::vec(pos(4.0), 1..8),
            r in 0.1..1.5f64,
        ) {
            let mut t = CoverTracker::new(&points, &goals, r);
            for (m, to) in moves.into_iter().enumerate() {
                let before = coverage_brute_force(&points, &goals, r).expect("ok");
                let g = (3 * m) % goals.len();
                let d = t.delta(g, to);
                t.apply_move(g, to);
                goals[g] = to;
                let after = coverage_brute_force(&points, &goals, r).expect("ok");
                prop_assert_eq!(t.ratio(), after);
                prop_assert_eq!(t.goal(g), to);
                let n = points.len() as f64;
                prop_assert!(((after - before) * n - d as f64).abs() < 1e-6);
            }
        }
    }
}

//! The coverage ratio of paper §3.2.3 and the candidate points it is measured on.
//!
//! `Coverage(P, D, r) = |{p ∈ P : min_{d∈D} |p − d| ≤ r}| / |P|`: the share of candidate points
//! within the sensing radius `r` of some goal. [`coverage`] buckets the goals in a uniform grid
//! (cell ≥ `r`, a point looks at the ±2 neighbouring cells, a superset of every goal within `r`
//! even under rounding) and so agrees exactly with [`coverage_brute_force`], which tests every
//! pair.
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

use crate::{MothershipError, Result, check_finite, check_positive};
use laei_transforms::VmasPos;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// Above this many point–goal pairs [`coverage`] uses the grid.
const BRUTE_FORCE_PAIRS: usize = 4096;
/// Upper bound on lattice points [`CandidateSampling::Grid`] may generate.
pub const MAX_GRID_POINTS: usize = 4_000_000;

/// A uniform grid of buckets over a point set, for "everything within `r` of q" queries.
#[derive(Debug)]
pub(crate) struct Grid {
    origin: VmasPos,
    cell: f64,
    buckets: HashMap<(i64, i64), Vec<usize>>,
}

impl Grid {
    /// Buckets `items` (finite) for radius-`r` queries (`r` finite, `> 0`). The cell is `r`, or
    /// larger when the extent would need more than 10⁶ cells per axis.
    pub(crate) fn new(items: &[VmasPos], r: f64) -> Self {
        let (lo, hi) = bbox(items);
        let extent = (hi.x - lo.x).max(hi.y - lo.y);
        let cell = r.max(extent / 1.0e6);
        let mut g = Self {
            origin: lo,
            cell,
            buckets: HashMap::new(),
        };
        for (i, p) in items.iter().enumerate() {
            let k = g.key(*p);
            g.buckets.entry(k).or_default().push(i);
        }
        g
    }

    fn key(&self, p: VmasPos) -> (i64, i64) {
        // `as` saturates for out-of-range values: a far-away query lands in a far-away cell.
        (
            ((p.x - self.origin.x) / self.cell).floor() as i64,
            ((p.y - self.origin.y) / self.cell).floor() as i64,
        )
    }

    /// Calls `f` for every item index in the ±2 cells around `q` (a superset of the items within
    /// `r` of `q`); stops early when `f` returns `true`. Returns whether it stopped early.
    pub(crate) fn any_near(&self, q: VmasPos, mut f: impl FnMut(usize) -> bool) -> bool {
        let (kx, ky) = self.key(q);
        for dx in -2i64..=2 {
            for dy in -2i64..=2 {
                let k = (kx.saturating_add(dx), ky.saturating_add(dy));
                if let Some(v) = self.buckets.get(&k) {
                    for &i in v {
                        if f(i) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// Calls `f` for every item index in the ±2 cells around `q`.
    pub(crate) fn for_each_near(&self, q: VmasPos, mut f: impl FnMut(usize)) {
        self.any_near(q, |i| {
            f(i);
            false
        });
    }
}

/// Lower-left and upper-right corners of the bounding box (`(0,0)` twice when empty).
pub(crate) fn bbox(ps: &[VmasPos]) -> (VmasPos, VmasPos) {
    let Some(first) = ps.first() else {
        return (VmasPos::ZERO, VmasPos::ZERO);
    };
    ps.iter().fold((*first, *first), |(lo, hi), p| {
        (
            VmasPos::new(lo.x.min(p.x), lo.y.min(p.y)),
            VmasPos::new(hi.x.max(p.x), hi.y.max(p.y)),
        )
    })
}

fn validate(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<()> {
    check_positive("r", r)?;
    check_finite("points", points)?;
    check_finite("goals", goals)?;
    if points.is_empty() {
        return Err(MothershipError::Empty("candidate points"));
    }
    Ok(())
}

/// `Coverage(P, D, r)` in `[0, 1]`. `points` must be non-empty; no goals cover nothing (0).
pub fn coverage(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<f64> {
    validate(points, goals, r)?;
    if points.len().saturating_mul(goals.len()) <= BRUTE_FORCE_PAIRS {
        return Ok(brute_unchecked(points, goals, r));
    }
    let grid = Grid::new(goals, r);
    let covered = points
        .iter()
        .filter(|p| grid.any_near(**p, |g| p.distance(goals[g]) <= r))
        .count();
    Ok(covered as f64 / points.len() as f64)
}

/// The same ratio by testing every point against every goal (reference for tests).
pub fn coverage_brute_force(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Result<f64> {
    validate(points, goals, r)?;
    Ok(brute_unchecked(points, goals, r))
}

fn brute_unchecked(points: &[VmasPos], goals: &[VmasPos], r: f64) -> f64 {
    let covered = points
        .iter()
        .filter(|p| goals.iter().any(|g| p.distance(*g) <= r))
        .count();
    covered as f64 / points.len() as f64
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
    let grid = Grid::new(goals, r);
    let within = |p: VmasPos| -> usize {
        let mut m = 0;
        grid.for_each_near(p, |g| {
            if p.distance(goals[g]) <= r {
                m += 1;
            }
        });
        m
    };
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

/// Incremental coverage for perturbation: the candidate points bucketed once, plus how many goals
/// cover each point, so moving one goal costs only the points near its old and new place.
#[derive(Debug)]
pub(crate) struct CoverTracker<'a> {
    points: &'a [VmasPos],
    r: f64,
    grid: Grid,
    counts: Vec<u32>,
    covered: usize,
}

impl<'a> CoverTracker<'a> {
    /// `points` non-empty and finite, goals finite, `r > 0` finite (validated by the caller).
    pub(crate) fn new(points: &'a [VmasPos], goals: &[VmasPos], r: f64) -> Self {
        let grid = Grid::new(points, r);
        let mut t = Self {
            points,
            r,
            grid,
            counts: vec![0; points.len()],
            covered: 0,
        };
        for g in goals {
            t.add(*g);
        }
        t
    }

    fn add(&mut self, g: VmasPos) {
        let (points, r) = (self.points, self.r);
        let counts = &mut self.counts;
        let covered = &mut self.covered;
        self.grid.for_each_near(g, |i| {
            if points[i].distance(g) <= r {
                if counts[i] == 0 {
                    *covered += 1;
                }
                counts[i] += 1;
            }
        });
    }

    fn remove(&mut self, g: VmasPos) {
        let (points, r) = (self.points, self.r);
        let counts = &mut self.counts;
        let covered = &mut self.covered;
        self.grid.for_each_near(g, |i| {
            if points[i].distance(g) <= r {
                counts[i] = counts[i].saturating_sub(1);
                if counts[i] == 0 {
                    *covered -= 1;
                }
            }
        });
    }

    /// Covered points gained minus lost if the goal at `old` moved to `new`.
    pub(crate) fn delta(&self, old: VmasPos, new: VmasPos) -> i64 {
        let (points, r) = (self.points, self.r);
        let mut d = 0i64;
        self.grid.for_each_near(old, |i| {
            let p = points[i];
            if self.counts[i] == 1 && p.distance(old) <= r && p.distance(new) > r {
                d -= 1;
            }
        });
        self.grid.for_each_near(new, |i| {
            let p = points[i];
            if self.counts[i] == 0 && p.distance(new) <= r {
                d += 1;
            }
        });
        d
    }

    pub(crate) fn apply_move(&mut self, old: VmasPos, new: VmasPos) {
        self.remove(old);
        self.add(new);
    }

    pub(crate) fn ratio(&self) -> f64 {
        self.covered as f64 / self.points.len() as f64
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
        fn tracker_delta_matches_recount(
            points in prop::collection::vec(pos(3.0), 1..300),
            mut goals in prop::collection::vec(pos(3.0), 1..10),
            to in pos(4.0),
            r in 0.1..1.5f64,
        ) {
            let mut t = CoverTracker::new(&points, &goals, r);
            let before = coverage_brute_force(&points, &goals, r).expect("ok");
            let d = t.delta(goals[0], to);
            t.apply_move(goals[0], to);
            goals[0] = to;
            let after = coverage_brute_force(&points, &goals, r).expect("ok");
            prop_assert_eq!(t.ratio(), after);
            let n = points.len() as f64;
            prop_assert!(((after - before) * n - d as f64).abs() < 1e-6);
        }
    }
}

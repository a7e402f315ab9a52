//! Fault-aware recovery (paper §3.2.3): after UAV failures, new virtual goals `D*` for the
//! operational UAVs `U'` and their travel-distance-optimal assignment.
//!
//! [`recover`] runs, in order:
//! 1. **Candidates** `P`: [`candidate_points`] over the union of the sensing discs of the
//!    *original* goals (see [`crate::coverage`]).
//! 2. **Before**: `D'` = the original goals minus those of the failed UAVs;
//!    `coverage_before = Coverage(P, D', r)` (Table 1, "Before Optimization").
//! 3. **k-means** on `P` with `k = |U'|` clusters → centroids, `coverage_after_kmeans`.
//! 4. **Start**: the k-means centroids (the paper's procedure). With
//!    [`RecoveryParams::start_from_best`] (default) and `|D'| = |U'|`, step 5 also runs from `D'`
//!    and the better final goal set wins (so recovery never ends below the "before" figure);
//!    [`RecoveryPlan::start`] says which won, `perturbations_tried` counts both runs.
//! 5. **Perturbation** ([`perturb_goals`]): `tries_per_goal` rounds; in each, every goal in turn
//!    gets a Gaussian step `N(0, (step_over_r·r)²)` per axis, accepted only if coverage strictly
//!    increases (exact integer count of covered points). `coverage_after_perturbation` is the
//!    final value (Table 1, "After Optimization"), never below the start's coverage.
//! 6. **Assignment**: [`optimal_assignment`] of the operational UAVs to `D*` (square, `|U'|`).

use crate::assign::optimal_assignment;
use crate::coverage::{CandidateSampling, CoverTracker, candidate_points, coverage, validate};
use crate::kmeans::{KMeansParams, kmeans};
use crate::{MothershipError, Result, check_finite, check_positive};
use laei_transforms::VmasPos;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Recovery parameters (VMAS units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryParams {
    /// Sensing radius `r` of the coverage metric (> 0). Default 0.3.
    pub r: f64,
    /// How candidate points are sampled. Default 2000 points uniform in `⋃ B(d, r)`.
    pub sampling: CandidateSampling,
    /// k-means settings. Default 100 Lloyd iterations at most.
    pub kmeans: KMeansParams,
    /// Perturbation step: standard deviation per axis as a fraction of `r` (> 0). Default 0.25.
    pub step_over_r: f64,
    /// Perturbation rounds; each round proposes one move for every goal. Default 50.
    pub tries_per_goal: usize,
    /// Also perturb from `D'` and keep whichever final goal set covers more. Default true.
    pub start_from_best: bool,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            r: 0.3,
            sampling: CandidateSampling::default(),
            kmeans: KMeansParams::default(),
            step_over_r: 0.25,
            tries_per_goal: 50,
            start_from_best: true,
        }
    }
}

/// Which goal set the perturbation started from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoveryStart {
    /// The k-means centroids (the paper's procedure).
    KMeans,
    /// The surviving original goals `D'`, whose perturbed version covered more.
    Remaining,
}

/// The outcome of [`recover`].
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryPlan {
    /// The new virtual goals `D*`, one per operational UAV.
    pub goals: Vec<VmasPos>,
    /// `assignment[i]` = index into `goals` for operational UAV `i` (travel-distance optimal).
    pub assignment: Vec<usize>,
    /// `Coverage(P, D', r)`: surviving original goals.
    pub coverage_before: f64,
    /// `Coverage(P, k-means centroids, r)`.
    pub coverage_after_kmeans: f64,
    /// `Coverage(P, D*, r)` after perturbation.
    pub coverage_after_perturbation: f64,
    /// Perturbation proposals made.
    pub perturbations_tried: usize,
    /// Proposals accepted.
    pub accepted: usize,
    /// Where the perturbation started.
    pub start: RecoveryStart,
    /// `|P|`.
    pub candidate_count: usize,
}

/// What [`perturb_goals`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerturbStats {
    pub tried: usize,
    pub accepted: usize,
    pub before: f64,
    pub after: f64,
}

/// A standard normal draw (Box–Muller).
fn std_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.r#gen::<f64>(); // (0, 1]
    let u2: f64 = rng.r#gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Stochastic perturbation of `goals` on the candidate points: `tries_per_goal` rounds, each
/// proposing `goal + N(0, sigma²)` per axis for every goal in turn, accepted only when
/// `Coverage(points, goals, r)` strictly increases. Coverage never decreases.
pub fn perturb_goals(
    points: &[VmasPos],
    goals: &mut [VmasPos],
    r: f64,
    sigma: f64,
    tries_per_goal: usize,
    rng: &mut ChaCha8Rng,
) -> Result<PerturbStats> {
    check_perturb(points, goals, r, sigma)?;
    let mut t = CoverTracker::new(points, goals, r);
    Ok(perturb_tracked(&mut t, goals, sigma, tries_per_goal, rng))
}

/// The input checks of [`perturb_goals`], in its order.
fn check_perturb(points: &[VmasPos], goals: &[VmasPos], r: f64, sigma: f64) -> Result<()> {
    check_positive("r", r)?;
    check_positive("sigma", sigma)?;
    check_finite("points", points)?;
    check_finite("goals", goals)?;
    if points.is_empty() {
        return Err(MothershipError::Empty("candidate points"));
    }
    Ok(())
}

/// [`perturb_goals`] on a tracker that holds `goals` (checked inputs).
fn perturb_tracked(
    t: &mut CoverTracker,
    goals: &mut [VmasPos],
    sigma: f64,
    tries_per_goal: usize,
    rng: &mut ChaCha8Rng,
) -> PerturbStats {
    let before = t.ratio();
    let (mut tried, mut accepted) = (0, 0);
    for _ in 0..tries_per_goal {
        for (i, g) in goals.iter_mut().enumerate() {
            let old = t.goal(i);
            let new = VmasPos::new(
                old.x + sigma * std_normal(rng),
                old.y + sigma * std_normal(rng),
            );
            tried += 1;
            if new.is_finite() && t.improves(i, new) {
                t.apply_move(i, new);
                *g = new;
                accepted += 1;
            }
        }
    }
    PerturbStats {
        tried,
        accepted,
        before,
        after: t.ratio(),
    }
}

/// Plans recovery for the operational UAVs at `operational_positions` (`|U'| ≥ 1`) given the
/// mission's `original_goals` `D` and `failed`, the indices into `original_goals` of the goals
/// whose UAVs failed (with the identity assignment: the failed UAVs' indices). See the module
/// docs for the steps.
pub fn recover(
    operational_positions: &[VmasPos],
    original_goals: &[VmasPos],
    failed: &[usize],
    params: &RecoveryParams,
    rng: &mut ChaCha8Rng,
) -> Result<RecoveryPlan> {
    check_finite("operational_positions", operational_positions)?;
    check_finite("original_goals", original_goals)?;
    check_positive("r", params.r)?;
    check_positive("step_over_r", params.step_over_r)?;
    let k = operational_positions.len();
    if k == 0 {
        return Err(MothershipError::Empty("operational UAVs"));
    }
    if original_goals.is_empty() {
        return Err(MothershipError::Empty("original goals"));
    }
    let mut is_failed = vec![false; original_goals.len()];
    for &f in failed {
        match is_failed.get_mut(f) {
            Some(slot) if !*slot => *slot = true,
            _ => {
                return Err(MothershipError::BadFailedIndex {
                    index: f,
                    len: original_goals.len(),
                });
            }
        }
    }
    let remaining: Vec<VmasPos> = original_goals
        .iter()
        .zip(&is_failed)
        .filter(|(_, f)| !**f)
        .map(|(g, _)| *g)
        .collect();

    let points = candidate_points(original_goals, params.r, params.sampling, rng)?;
    // One tracker (one bucketing of the points) serves both perturbation runs, and its exact
    // counts give the coverage figures the plain `coverage` calls would (same inputs checked in
    // the same order, so the same errors).
    let second_run = params.start_from_best && remaining.len() == k;
    validate(&points, &remaining, params.r)?;
    let coverage_before = if second_run {
        None
    } else {
        Some(coverage(&points, &remaining, params.r)?)
    };
    let km = kmeans(&points, k, &params.kmeans, rng)?;
    validate(&points, &km.centroids, params.r)?;

    let sigma = params.step_over_r * params.r;
    let mut goals = km.centroids;
    check_perturb(&points, &goals, params.r, sigma)?;
    let mut t = CoverTracker::new(&points, &goals, params.r);
    let coverage_after_kmeans = t.ratio();
    let mut stats = perturb_tracked(&mut t, &mut goals, sigma, params.tries_per_goal, rng);
    let mut start = RecoveryStart::KMeans;
    let mut tried = stats.tried;
    let coverage_before = match coverage_before {
        Some(c) => c,
        None => {
            let mut alt = remaining;
            check_perturb(&points, &alt, params.r, sigma)?;
            t.reset(&alt);
            let before = t.ratio();
            let s2 = perturb_tracked(&mut t, &mut alt, sigma, params.tries_per_goal, rng);
            tried += s2.tried;
            if s2.after > stats.after {
                goals = alt;
                stats = s2;
                start = RecoveryStart::Remaining;
            }
            before
        }
    };
    let assignment = optimal_assignment(operational_positions, &goals)?;
    Ok(RecoveryPlan {
        goals,
        assignment,
        coverage_before,
        coverage_after_kmeans,
        coverage_after_perturbation: stats.after,
        perturbations_tried: tried,
        accepted: stats.accepted,
        start,
        candidate_count: points.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assign::brute_force_assignment;
    use crate::assign::total_cost;
    use crate::coverage::coverage_brute_force;
    use proptest::prelude::{ProptestConfig, any, prop_assert, prop_assert_eq, proptest};
    use rand::SeedableRng;

    fn layout(rng: &mut ChaCha8Rng, n: usize) -> Vec<VmasPos> {
        (0..n)
            .map(|_| VmasPos::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
            .collect()
    }

    #[test]
    fn recover_is_consistent_and_deterministic() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let goals = layout(&mut rng, 5);
        let uavs = layout(&mut rng, 4);
        let p = RecoveryParams::default();
        let a = recover(&uavs, &goals, &[2], &p, &mut ChaCha8Rng::seed_from_u64(5)).expect("ok");
        let b = recover(&uavs, &goals, &[2], &p, &mut ChaCha8Rng::seed_from_u64(5)).expect("ok");
        assert_eq!(a, b);
        assert_eq!(a.goals.len(), 4);
        assert_eq!(a.perturbations_tried, 2 * 4 * p.tries_per_goal);
        assert!(a.coverage_after_perturbation >= a.coverage_before);
        assert!(a.coverage_after_perturbation >= a.coverage_after_kmeans.min(a.coverage_before));
        let opt = total_cost(&uavs, &a.goals, &a.assignment).expect("valid");
        let bf = brute_force_assignment(&uavs, &a.goals).expect("ok");
        assert!((opt - total_cost(&uavs, &a.goals, &bf).expect("valid")).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let g = [VmasPos::new(0.0, 0.0), VmasPos::new(1.0, 0.0)];
        let u = [VmasPos::new(0.0, 0.0)];
        let p = RecoveryParams::default();
        assert!(recover(&[], &g, &[0], &p, &mut rng).is_err());
        assert!(recover(&u, &[], &[], &p, &mut rng).is_err());
        assert!(recover(&u, &g, &[2], &p, &mut rng).is_err());
        assert!(recover(&u, &g, &[0, 0], &p, &mut rng).is_err());
        assert!(recover(&[VmasPos::new(f64::NAN, 0.0)], &g, &[0], &p, &mut rng).is_err());
        let bad_r = RecoveryParams { r: 0.0, ..p };
        assert!(recover(&u, &g, &[0], &bad_r, &mut rng).is_err());
        let bad_step = RecoveryParams {
            step_over_r: f64::NAN,
            ..p
        };
        assert!(recover(&u, &g, &[0], &bad_step, &mut rng).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn perturbation_never_lowers_coverage(seed in any::<u64>(), n in 1usize..8, r in 0.1..0.6f64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let orig = layout(&mut rng, n + 1);
            let pts = candidate_points(&orig, r, CandidateSampling::UniformInDiscs { count: 400 }, &mut rng)
                .expect("ok");
            let mut goals = layout(&mut rng, n);
            let before = coverage_brute_force(&pts, &goals, r).expect("ok");
            let s = perturb_goals(&pts, &mut goals, r, 0.3 * r, 10, &mut rng).expect("ok");
            let after = coverage_brute_force(&pts, &goals, r).expect("ok");
            prop_assert_eq!(s.before, before);
            prop_assert_eq!(s.after, after);
            prop_assert!(after >= before);
            prop_assert!(s.accepted == 0 || after > before);
        }
    }
}

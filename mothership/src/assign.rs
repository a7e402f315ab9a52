//! Goal assignment (paper §3.2.1 and the recovery re-assignment of §3.2.3).
//!
//! An assignment is a `Vec<usize>` with one entry per UAV: `assignment[i]` is the index into
//! `goals` of UAV `i`'s destination `d_π(i)`. Assignments are injective (no goal is shared); when
//! there are more goals than UAVs some goals stay unassigned.
//!
//! * [`pairwise_exchange`]: the paper's lightweight heuristic. For every pair `(i, j)` it computes
//!   `C_cur = |p_i − d_π(i)| + |p_j − d_π(j)|` and `C_swap = |p_i − d_π(j)| + |p_j − d_π(i)|` and
//!   swaps when `C_swap + ε < C_cur`. Passes over all pairs repeat until a pass makes no swap.
//!   Every swap lowers the total cost by more than `ε > 0`, so at most `C_0 / ε` swaps can happen
//!   and the loop terminates; a round cap bounds the work regardless.
//! * [`optimal_assignment`]: `π* = argmin Σ |p_i − d_π(i)|` by the Jonker–Volgenant solver of the
//!   `lsap` crate (SciPy's `linear_sum_assignment`), rectangular when `|D| > |U|`.
//! * [`brute_force_assignment`]: exhaustive search, for tests (`|U| ≤ 8`).

use crate::{MothershipError, Result, check_finite, check_positive};
use laei_transforms::VmasPos;

/// Default cap on the number of full passes of [`pairwise_exchange`].
pub const MAX_EXCHANGE_ROUNDS: usize = 1000;

/// What one run of the pairwise exchange did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExchangeStats {
    /// Swaps accepted.
    pub swaps: usize,
    /// Passes over all pairs (the last one, if converged, made no swap).
    pub rounds: usize,
    /// Total cost before.
    pub before: f64,
    /// Total cost after.
    pub after: f64,
    /// True when the last pass made no swap (false only when the round cap stopped it).
    pub converged: bool,
}

fn validate(positions: &[VmasPos], goals: &[VmasPos], assignment: &[usize]) -> Result<()> {
    check_finite("positions", positions)?;
    check_finite("goals", goals)?;
    if assignment.len() != positions.len() {
        return Err(MothershipError::AssignmentLength {
            expected: positions.len(),
            got: assignment.len(),
        });
    }
    let mut used = vec![false; goals.len()];
    for (uav, &goal) in assignment.iter().enumerate() {
        let slot = used
            .get_mut(goal)
            .ok_or(MothershipError::AssignmentOutOfRange {
                uav,
                goal,
                goals: goals.len(),
            })?;
        if *slot {
            return Err(MothershipError::AssignmentNotInjective { goal });
        }
        *slot = true;
    }
    Ok(())
}

/// `Σ_i |p_i − d_assignment[i]|`, after validating the inputs.
pub fn total_cost(positions: &[VmasPos], goals: &[VmasPos], assignment: &[usize]) -> Result<f64> {
    validate(positions, goals, assignment)?;
    Ok(cost_unchecked(positions, goals, assignment))
}

fn cost_unchecked(positions: &[VmasPos], goals: &[VmasPos], assignment: &[usize]) -> f64 {
    positions
        .iter()
        .zip(assignment)
        .map(|(p, &g)| p.distance(goals[g]))
        .sum()
}

/// One pass over all pairs `i < j` (in index order), swapping whenever `C_swap + ε < C_cur`.
/// Returns the number of swaps made. Inputs must already be validated.
fn round_unchecked(
    positions: &[VmasPos],
    goals: &[VmasPos],
    assignment: &mut [usize],
    epsilon: f64,
) -> usize {
    let n = positions.len();
    let mut swaps = 0;
    for i in 0..n {
        for j in (i + 1)..n {
            let (pi, pj) = (positions[i], positions[j]);
            let (di, dj) = (goals[assignment[i]], goals[assignment[j]]);
            let cur = pi.distance(di) + pj.distance(dj);
            let swap = pi.distance(dj) + pj.distance(di);
            if swap + epsilon < cur {
                assignment.swap(i, j);
                swaps += 1;
            }
        }
    }
    swaps
}

/// A single pass of the pairwise exchange (what a mothership does per supervisory tick when it
/// wants bounded work). Returns the number of swaps.
pub fn pairwise_exchange_round(
    positions: &[VmasPos],
    goals: &[VmasPos],
    assignment: &mut [usize],
    epsilon: f64,
) -> Result<usize> {
    check_positive("epsilon", epsilon)?;
    validate(positions, goals, assignment)?;
    Ok(round_unchecked(positions, goals, assignment, epsilon))
}

/// Pairwise exchange until a pass makes no swap, at most [`MAX_EXCHANGE_ROUNDS`] passes.
///
/// `epsilon` (the η entry `τ_reassign`) must be finite and `> 0`. The total cost never rises:
/// every accepted swap lowers it by more than `epsilon`.
pub fn pairwise_exchange(
    positions: &[VmasPos],
    goals: &[VmasPos],
    assignment: &mut [usize],
    epsilon: f64,
) -> Result<ExchangeStats> {
    pairwise_exchange_capped(positions, goals, assignment, epsilon, MAX_EXCHANGE_ROUNDS)
}

/// [`pairwise_exchange`] with an explicit cap on the number of passes (`max_rounds ≥ 1`).
pub fn pairwise_exchange_capped(
    positions: &[VmasPos],
    goals: &[VmasPos],
    assignment: &mut [usize],
    epsilon: f64,
    max_rounds: usize,
) -> Result<ExchangeStats> {
    check_positive("epsilon", epsilon)?;
    if max_rounds == 0 {
        return Err(MothershipError::InvalidParameter {
            name: "max_rounds",
            value: 0.0,
            reason: "must be ≥ 1",
        });
    }
    validate(positions, goals, assignment)?;
    let before = cost_unchecked(positions, goals, assignment);
    let mut swaps = 0;
    let mut rounds = 0;
    let mut converged = false;
    while rounds < max_rounds {
        rounds += 1;
        let s = round_unchecked(positions, goals, assignment, epsilon);
        swaps += s;
        if s == 0 {
            converged = true;
            break;
        }
    }
    Ok(ExchangeStats {
        swaps,
        rounds,
        before,
        after: cost_unchecked(positions, goals, assignment),
        converged,
    })
}

/// The travel-distance-optimal assignment: every UAV gets a distinct goal, minimising
/// `Σ_i |p_i − d_π(i)|`. Needs `|goals| ≥ |positions|` (extra goals stay unassigned); with fewer
/// goals use [`optimal_partial_assignment`].
pub fn optimal_assignment(positions: &[VmasPos], goals: &[VmasPos]) -> Result<Vec<usize>> {
    if goals.len() < positions.len() {
        return Err(MothershipError::TooFewGoals {
            uavs: positions.len(),
            goals: goals.len(),
        });
    }
    let partial = optimal_partial_assignment(positions, goals)?;
    partial
        .into_iter()
        .map(|g| g.ok_or_else(|| MothershipError::Solver("a UAV was left unassigned".into())))
        .collect()
}

/// The travel-distance-optimal matching for any `|U|`, `|D|`: `min(|U|, |D|)` UAVs get distinct
/// goals (`Some(goal)`), the rest `None`. Minimises the total distance over the matched pairs.
pub fn optimal_partial_assignment(
    positions: &[VmasPos],
    goals: &[VmasPos],
) -> Result<Vec<Option<usize>>> {
    check_finite("positions", positions)?;
    check_finite("goals", goals)?;
    let (nr, nc) = (positions.len(), goals.len());
    let mut out = vec![None; nr];
    if nr == 0 || nc == 0 {
        return Ok(out);
    }
    let mut cost = Vec::with_capacity(nr * nc);
    for p in positions {
        cost.extend(goals.iter().map(|g| p.distance(*g)));
    }
    let (rows, cols) =
        lsap::solve(nr, nc, &cost, false).map_err(|e| MothershipError::Solver(e.to_string()))?;
    for (r, c) in rows.into_iter().zip(cols) {
        let slot = out
            .get_mut(r)
            .ok_or_else(|| MothershipError::Solver(format!("row {r} out of range")))?;
        if c >= nc {
            return Err(MothershipError::Solver(format!("column {c} out of range")));
        }
        *slot = Some(c);
    }
    Ok(out)
}

/// Exhaustive search over all injective assignments (for tests): `|goals| ≥ |positions|`, and
/// `|positions| ≤ 8`, `|goals| ≤ 10` so it stays cheap. Ties keep the lexicographically first.
pub fn brute_force_assignment(positions: &[VmasPos], goals: &[VmasPos]) -> Result<Vec<usize>> {
    check_finite("positions", positions)?;
    check_finite("goals", goals)?;
    if goals.len() < positions.len() {
        return Err(MothershipError::TooFewGoals {
            uavs: positions.len(),
            goals: goals.len(),
        });
    }
    if positions.len() > 8 || goals.len() > 10 {
        return Err(MothershipError::InvalidParameter {
            name: "brute force size",
            value: positions.len().max(goals.len()) as f64,
            reason: "brute force is limited to ≤ 8 UAVs and ≤ 10 goals",
        });
    }
    let mut best = (f64::INFINITY, Vec::new());
    let mut cur = Vec::with_capacity(positions.len());
    let mut used = vec![false; goals.len()];
    search(positions, goals, &mut cur, &mut used, 0.0, &mut best);
    Ok(best.1)
}

fn search(
    positions: &[VmasPos],
    goals: &[VmasPos],
    cur: &mut Vec<usize>,
    used: &mut [bool],
    cost: f64,
    best: &mut (f64, Vec<usize>),
) {
    let i = cur.len();
    if i == positions.len() {
        if cost < best.0 {
            *best = (cost, cur.clone());
        }
        return;
    }
    for g in 0..goals.len() {
        if !used[g] {
            used[g] = true;
            cur.push(g);
            search(
                positions,
                goals,
                cur,
                used,
                cost + positions[i].distance(goals[g]),
                best,
            );
            cur.pop();
            used[g] = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pos() -> impl Strategy<Value = VmasPos> {
        (-10.0..10.0f64, -10.0..10.0f64).prop_map(|(x, y)| VmasPos::new(x, y))
    }

    fn instance(max_n: usize) -> impl Strategy<Value = (Vec<VmasPos>, Vec<VmasPos>, Vec<usize>)> {
        (1..=max_n).prop_flat_map(|n| {
            (
                prop::collection::vec(pos(), n),
                prop::collection::vec(pos(), n),
                Just((0..n).collect::<Vec<_>>()).prop_shuffle(),
            )
        })
    }

    #[test]
    fn one_crossing_pair_is_swapped() {
        let p = [VmasPos::new(0.0, 0.0), VmasPos::new(1.0, 0.0)];
        let g = [VmasPos::new(1.0, 1.0), VmasPos::new(0.0, 1.0)];
        let mut a = vec![0, 1];
        let s = pairwise_exchange(&p, &g, &mut a, 1e-3).expect("valid");
        assert_eq!(a, vec![1, 0]);
        assert_eq!(s.swaps, 1);
        assert!(s.converged);
        assert!(s.after < s.before);
        assert!((s.after - 2.0).abs() < 1e-12);
    }

    #[test]
    fn epsilon_blocks_marginal_swaps() {
        // Swapping saves 2 − 2·√(0.5² + 1²)·… ; with a large ε nothing changes.
        let p = [VmasPos::new(0.0, 0.0), VmasPos::new(1.0, 0.0)];
        let g = [VmasPos::new(0.6, 1.0), VmasPos::new(0.4, 1.0)];
        let mut a = vec![0, 1];
        let gain = total_cost(&p, &g, &a).expect("ok") - total_cost(&p, &g, &[1, 0]).expect("ok");
        assert!(gain > 0.0);
        let s = pairwise_exchange(&p, &g, &mut a, gain + 1e-9).expect("valid");
        assert_eq!(s.swaps, 0);
        assert_eq!(a, vec![0, 1]);
        let s = pairwise_exchange(&p, &g, &mut a, gain * 0.5).expect("valid");
        assert_eq!(s.swaps, 1);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = [VmasPos::new(0.0, 0.0), VmasPos::new(f64::NAN, 0.0)];
        let g = [VmasPos::new(1.0, 1.0), VmasPos::new(0.0, 1.0)];
        let mut a = vec![0, 1];
        assert!(matches!(
            pairwise_exchange(&p, &g, &mut a, 0.1),
            Err(MothershipError::NonFinitePosition {
                what: "positions",
                index: 1
            })
        ));
        let p = [VmasPos::new(0.0, 0.0), VmasPos::new(1.0, 0.0)];
        for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(pairwise_exchange(&p, &g, &mut a, eps).is_err());
        }
        assert!(pairwise_exchange(&p, &g, &mut [0, 0], 0.1).is_err());
        assert!(pairwise_exchange(&p, &g, &mut [0, 2], 0.1).is_err());
        assert!(pairwise_exchange(&p, &g, &mut [0], 0.1).is_err());
        assert!(optimal_assignment(&p, &g[..1]).is_err());
        assert!(optimal_assignment(&[VmasPos::new(f64::INFINITY, 0.0)], &g).is_err());
    }

    #[test]
    fn partial_assignment_when_goals_are_scarce() {
        let p = [
            VmasPos::new(0.0, 0.0),
            VmasPos::new(10.0, 0.0),
            VmasPos::new(5.0, 0.0),
        ];
        let g = [VmasPos::new(9.0, 0.0), VmasPos::new(1.0, 0.0)];
        let a = optimal_partial_assignment(&p, &g).expect("ok");
        assert_eq!(a, vec![Some(1), Some(0), None]);
        assert_eq!(
            optimal_assignment(&[], &g).expect("ok"),
            Vec::<usize>::new()
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        #[test]
        fn exchange_never_raises_cost_and_terminates((p, g, a0) in instance(30), eps in 1e-6..0.5f64) {
            let mut a = a0.clone();
            let s = pairwise_exchange(&p, &g, &mut a, eps).expect("valid instance");
            prop_assert!(s.converged);
            prop_assert!(s.after <= s.before + 1e-9);
            prop_assert!(s.before - s.after >= eps * s.swaps as f64 - 1e-9);
            let recomputed = total_cost(&p, &g, &a).expect("still a valid assignment");
            prop_assert!((recomputed - s.after).abs() < 1e-9);
            // Converged: no pair is left that the rule would swap.
            prop_assert_eq!(pairwise_exchange_round(&p, &g, &mut a, eps).expect("ok"), 0);
            // Optimal is a lower bound.
            let opt = optimal_assignment(&p, &g).expect("square");
            prop_assert!(total_cost(&p, &g, &opt).expect("ok") <= s.after + 1e-9);
        }

        #[test]
        fn optimal_equals_brute_force((p, g, _a) in instance(8)) {
            let opt = optimal_assignment(&p, &g).expect("ok");
            let bf = brute_force_assignment(&p, &g).expect("ok");
            let c_opt = total_cost(&p, &g, &opt).expect("valid");
            let c_bf = total_cost(&p, &g, &bf).expect("valid");
            prop_assert!((c_opt - c_bf).abs() < 1e-9, "lsap {c_opt} vs brute {c_bf}");
        }

        #[test]
        fn optimal_equals_brute_force_rectangular(
            p in prop::collection::vec(pos(), 1..=6),
            extra in 1usize..=4,
            seed_goals in prop::collection::vec(pos(), 10),
        ) {
            let g = &seed_goals[..(p.len() + extra).min(10)];
            let opt = optimal_assignment(&p, g).expect("ok");
            prop_assert_eq!(opt.len(), p.len());
            let bf = brute_force_assignment(&p, g).expect("ok");
            let c_opt = total_cost(&p, g, &opt).expect("valid, injective");
            let c_bf = total_cost(&p, g, &bf).expect("valid");
            prop_assert!((c_opt - c_bf).abs() < 1e-9, "lsap {c_opt} vs brute {c_bf}");
        }
    }
}

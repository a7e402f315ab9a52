//! The paper's Table 1 scenario (§4.2): 5 UAVs, one fails, the remaining 4 re-cover the region.
//!
//! * [`table1_5_to_4`]: one fixed example. Goals on a pentagon of radius 0.45 around the origin
//!   (sensing discs of [`RecoveryParams::default`] radius `r = 0.3` overlap their neighbours),
//!   UAVs on a line at `y = −1.2`, UAV 2 fails, seed 2024.
//! * [`mean_over_random_failure_cases`]: `n_cases` layouts of 5 goals uniform in `[−1, 1]²`, 5
//!   UAV positions uniform in `[−1.5, 1.5]²`, a uniformly random failed UAV (its goal is dropped
//!   and it leaves the operational set), all drawn from one rng seeded with `seed`.

use crate::Result;
use crate::recovery::{RecoveryParams, RecoveryStart, recover};
use laei_transforms::VmasPos;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Coverage before (`D'`) and after (`D*`) optimisation, as in Table 1 (ratios in `[0, 1]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table1Row {
    pub before: f64,
    pub after_kmeans: f64,
    pub after: f64,
}

/// Means over random failure cases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailureCaseSummary {
    pub cases: usize,
    pub mean_before: f64,
    pub mean_after_kmeans: f64,
    pub mean_after: f64,
    /// Smallest `after − before` over the cases.
    pub min_gain: f64,
    /// Cases where the perturbed `D'` beat the perturbed k-means centroids.
    pub started_from_remaining: usize,
}

/// The fixed 5 → 4 example (see module docs).
pub fn table1_5_to_4() -> Result<Table1Row> {
    let goals: Vec<VmasPos> = (0..5)
        .map(|i| {
            let a = std::f64::consts::FRAC_PI_2 + i as f64 * std::f64::consts::TAU / 5.0;
            VmasPos::new(0.45 * a.cos(), 0.45 * a.sin())
        })
        .collect();
    let uavs: Vec<VmasPos> = (0..5)
        .filter(|&i| i != 2)
        .map(|i| VmasPos::new(-1.0 + 0.5 * i as f64, -1.2))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let plan = recover(&uavs, &goals, &[2], &RecoveryParams::default(), &mut rng)?;
    Ok(Table1Row {
        before: plan.coverage_before,
        after_kmeans: plan.coverage_after_kmeans,
        after: plan.coverage_after_perturbation,
    })
}

/// One random failure case of [`random_failure_cases`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailureCase {
    /// Coverage before, after k-means and after perturbation.
    pub row: Table1Row,
    /// Which goal set the winning perturbation started from.
    pub start: RecoveryStart,
}

/// The Table-1 figures of each of `n_cases` random failure cases (see module docs), in order.
pub fn random_failure_cases(n_cases: usize, seed: u64) -> Result<Vec<FailureCase>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params = RecoveryParams::default();
    let mut out = Vec::with_capacity(n_cases);
    for _ in 0..n_cases {
        let goals: Vec<VmasPos> = (0..5)
            .map(|_| VmasPos::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
            .collect();
        let all: Vec<VmasPos> = (0..5)
            .map(|_| VmasPos::new(rng.gen_range(-1.5..1.5), rng.gen_range(-1.5..1.5)))
            .collect();
        let f = rng.gen_range(0..5);
        let uavs: Vec<VmasPos> = all
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != f)
            .map(|(_, p)| *p)
            .collect();
        let plan = recover(&uavs, &goals, &[f], &params, &mut rng)?;
        out.push(FailureCase {
            row: Table1Row {
                before: plan.coverage_before,
                after_kmeans: plan.coverage_after_kmeans,
                after: plan.coverage_after_perturbation,
            },
            start: plan.start,
        });
    }
    Ok(out)
}

/// Mean Table-1 figures over `n_cases ≥ 1` random failure cases (see module docs).
pub fn mean_over_random_failure_cases(n_cases: usize, seed: u64) -> Result<FailureCaseSummary> {
    let cases = random_failure_cases(n_cases, seed)?;
    let (mut b, mut k, mut a) = (0.0, 0.0, 0.0);
    let mut min_gain = f64::INFINITY;
    for c in &cases {
        b += c.row.before;
        k += c.row.after_kmeans;
        a += c.row.after;
        min_gain = min_gain.min(c.row.after - c.row.before);
    }
    let n = n_cases.max(1) as f64;
    Ok(FailureCaseSummary {
        cases: n_cases,
        mean_before: b / n,
        mean_after_kmeans: k / n,
        mean_after: a / n,
        min_gain: if n_cases == 0 { 0.0 } else { min_gain },
        started_from_remaining: cases
            .iter()
            .filter(|c| c.start == RecoveryStart::Remaining)
            .count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_figures() {
        let row = table1_5_to_4().expect("ok");
        eprintln!(
            "Table 1, fixed 5→4 example: before (D') {:.2} %, after k-means {:.2} %, after perturbation (D*) {:.2} %",
            100.0 * row.before,
            100.0 * row.after_kmeans,
            100.0 * row.after
        );
        assert!(row.after >= row.before);
        let s = mean_over_random_failure_cases(100, 7).expect("ok");
        eprintln!(
            "Table 1, mean over {} random failure cases: before {:.2} %, after k-means {:.2} %, after {:.2} % (min gain {:.2} pp, {} started from D')",
            s.cases,
            100.0 * s.mean_before,
            100.0 * s.mean_after_kmeans,
            100.0 * s.mean_after,
            100.0 * s.min_gain,
            s.started_from_remaining
        );
        assert!(s.mean_after >= s.mean_before);
        assert!(s.min_gain >= 0.0);
    }
}

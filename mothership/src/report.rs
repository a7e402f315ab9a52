//! The paper's Table 1 (§4.2), reproduced and extended, as markdown and as plain numbers.
//!
//! [`table1_report`] gathers
//! * (a) the fixed 5 → 4 failure case of [`table1_5_to_4`]: coverage of `D'`, of the k-means
//!   centroids and of `D*` after perturbation (paper: 83.12 % → 85.76 %);
//! * (b) the mean over `cases` random failure cases of [`random_failure_cases`], with a 95 %
//!   confidence interval of each mean (normal approximation, `mean ± 1.96·s/√n`) and the smallest
//!   per-case gain;
//! * (c) the pairwise-exchange example of §3.2.1 / §4.2 ([`pairwise_example`]; paper: one swap,
//!   4.9606 → 4.9217): total travel distance of the initial assignment, after
//!   [`pairwise_exchange`], and of [`optimal_assignment`], and the gap to optimal.
//!
//! [`Table1Report`] holds the same numbers in plain structs (no serde), so a caller can put them
//! into JSON; [`table1_markdown`] renders them.

use crate::assign::{optimal_assignment, pairwise_exchange, total_cost};
use crate::table1::{Table1Row, random_failure_cases, table1_5_to_4};
use crate::{MothershipError, Result};
use laei_transforms::VmasPos;
use std::fmt::Write as _;

/// The exchange threshold `ε` (η's `τ_reassign`) of the pairwise example.
pub const PAIRWISE_EPSILON: f64 = 1e-3;

/// Mean, 95 % confidence interval of the mean, and extremes of one per-case figure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaseStats {
    pub mean: f64,
    /// `mean − 1.96·s/√n` (the mean itself when `n = 1`).
    pub ci95_low: f64,
    /// `mean + 1.96·s/√n`.
    pub ci95_high: f64,
    pub min: f64,
    pub max: f64,
}

impl CaseStats {
    /// Statistics of a non-empty sample.
    fn of(xs: &[f64]) -> Result<Self> {
        if xs.is_empty() {
            return Err(MothershipError::Empty("failure cases"));
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = if xs.len() > 1 {
            xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        let half = 1.96 * (var / n).sqrt();
        Ok(Self {
            mean,
            ci95_low: mean - half,
            ci95_high: mean + half,
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// Part (b): the random failure cases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomCasesSummary {
    pub cases: usize,
    pub seed: u64,
    /// `Coverage(P, D', r)`.
    pub before: CaseStats,
    /// Coverage of the k-means centroids.
    pub after_kmeans: CaseStats,
    /// Coverage of `D*`.
    pub after: CaseStats,
    /// Per-case `after − before` (its `min` is the smallest gain).
    pub gain: CaseStats,
    /// Cases whose winning perturbation started from `D'` instead of the k-means centroids.
    pub started_from_remaining: usize,
}

/// Part (c): the pairwise-exchange example (see [`pairwise_example`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PairwiseExample {
    pub positions: Vec<VmasPos>,
    pub goals: Vec<VmasPos>,
    pub initial: Vec<usize>,
    pub exchanged: Vec<usize>,
    pub optimal: Vec<usize>,
    pub cost_initial: f64,
    pub cost_exchanged: f64,
    pub cost_optimal: f64,
    pub swaps: usize,
    /// `cost_exchanged − cost_optimal` (≥ 0).
    pub gap_to_optimal: f64,
    /// `(cost_initial − cost_exchanged) / cost_initial`.
    pub improvement_ratio: f64,
}

/// Everything in the Table 1 report, as plain numbers (ratios in `[0, 1]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Report {
    /// (a) the fixed 5 → 4 case.
    pub fixed: Table1Row,
    /// (b) the random failure cases.
    pub random: RandomCasesSummary,
    /// (c) the pairwise-exchange example.
    pub pairwise: PairwiseExample,
}

/// The pairwise-exchange example: 5 UAVs on the line `y = 0` at `x = 0, …, 4`, 5 goals on
/// `y = 1`, one in front of each UAV except that the goals of UAVs 1 and 2 sit close together at
/// `x = 1.45` and `1.55`, and the initial assignment gives UAV 1 the farther one (1.55) and UAV 2
/// the nearer one (1.45): one crossing pair, everything else already optimal. One swap (with
/// `ε =` [`PAIRWISE_EPSILON`]) uncrosses it, a small saving like the paper's 0.78 %, and that is
/// also the travel-distance optimum (gap 0).
pub fn pairwise_example() -> Result<PairwiseExample> {
    let positions: Vec<VmasPos> = (0..5).map(|i| VmasPos::new(i as f64, 0.0)).collect();
    let goals = vec![
        VmasPos::new(0.0, 1.0),
        VmasPos::new(1.45, 1.0),
        VmasPos::new(1.55, 1.0),
        VmasPos::new(3.0, 1.0),
        VmasPos::new(4.0, 1.0),
    ];
    let initial = vec![0, 2, 1, 3, 4];
    let cost_initial = total_cost(&positions, &goals, &initial)?;
    let mut exchanged = initial.clone();
    let stats = pairwise_exchange(&positions, &goals, &mut exchanged, PAIRWISE_EPSILON)?;
    let optimal = optimal_assignment(&positions, &goals)?;
    let cost_optimal = total_cost(&positions, &goals, &optimal)?;
    Ok(PairwiseExample {
        cost_initial,
        cost_exchanged: stats.after,
        cost_optimal,
        swaps: stats.swaps,
        gap_to_optimal: stats.after - cost_optimal,
        improvement_ratio: (cost_initial - stats.after) / cost_initial,
        positions,
        goals,
        initial,
        exchanged,
        optimal,
    })
}

/// Computes the Table 1 report: the fixed case, `cases ≥ 1` random failure cases drawn from
/// `seed`, and the pairwise example (see the module docs).
pub fn table1_report(cases: usize, seed: u64) -> Result<Table1Report> {
    let fixed = table1_5_to_4()?;
    let rows = random_failure_cases(cases, seed)?;
    let pick = |f: fn(&Table1Row) -> f64| -> Vec<f64> { rows.iter().map(|c| f(&c.row)).collect() };
    let random = RandomCasesSummary {
        cases,
        seed,
        before: CaseStats::of(&pick(|r| r.before))?,
        after_kmeans: CaseStats::of(&pick(|r| r.after_kmeans))?,
        after: CaseStats::of(&pick(|r| r.after))?,
        gain: CaseStats::of(&pick(|r| r.after - r.before))?,
        started_from_remaining: rows
            .iter()
            .filter(|c| c.start == crate::RecoveryStart::Remaining)
            .count(),
    };
    Ok(Table1Report {
        fixed,
        random,
        pairwise: pairwise_example()?,
    })
}

/// The Table 1 report as markdown (see [`table1_report`] for the arguments).
pub fn table1_markdown(cases: usize, seed: u64) -> Result<String> {
    Ok(table1_report(cases, seed)?.to_markdown())
}

fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

impl Table1Report {
    /// Renders the report as markdown: three tables, one per part.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let (f, m, p) = (&self.fixed, &self.random, &self.pairwise);
        // `write!` into a String cannot fail.
        let _ = writeln!(
            s,
            "# Table 1: coverage ratio before and after optimisation\n"
        );
        let _ = writeln!(
            s,
            "Paper (§4.2): before 83.12 %, after 85.76 % (5 UAVs, one fails).\n"
        );
        let _ = writeln!(s, "## (a) Fixed 5 → 4 failure case\n");
        let _ = writeln!(s, "| configuration | coverage ratio |");
        let _ = writeln!(s, "| --- | ---: |");
        let _ = writeln!(s, "| before optimisation (D') | {} |", pct(f.before));
        let _ = writeln!(s, "| after k-means | {} |", pct(f.after_kmeans));
        let _ = writeln!(s, "| after perturbation (D*) | {} |", pct(f.after));
        let _ = writeln!(
            s,
            "\n## (b) Mean over {} random failure cases (seed {})\n",
            m.cases, m.seed
        );
        let _ = writeln!(
            s,
            "| configuration | mean | 95 % CI of the mean | min | max |"
        );
        let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: |");
        for (name, c) in [
            ("before optimisation (D')", &m.before),
            ("after k-means", &m.after_kmeans),
            ("after perturbation (D*)", &m.after),
            ("gain (D* − D')", &m.gain),
        ] {
            let _ = writeln!(
                s,
                "| {name} | {} | [{}, {}] | {} | {} |",
                pct(c.mean),
                pct(c.ci95_low),
                pct(c.ci95_high),
                pct(c.min),
                pct(c.max)
            );
        }
        let _ = writeln!(
            s,
            "\nSmallest gain {:.2} pp; {} of {} cases ended from the perturbed D' rather than the \
             perturbed k-means centroids.",
            100.0 * m.gain.min,
            m.started_from_remaining,
            m.cases
        );
        let _ = writeln!(s, "\n## (c) Pairwise exchange (§3.2.1)\n");
        let _ = writeln!(
            s,
            "5 UAVs at x = 0…4 on y = 0, goals on y = 1; UAVs 1 and 2 start with crossed goals \
             (x = 1.55 and 1.45). Paper: 4.9606 → 4.9217 with one swap (0.78 %).\n"
        );
        let _ = writeln!(s, "| assignment | total travel distance |");
        let _ = writeln!(s, "| --- | ---: |");
        let _ = writeln!(s, "| initial {:?} | {:.4} |", p.initial, p.cost_initial);
        let _ = writeln!(
            s,
            "| after pairwise exchange {:?} ({} swap{}) | {:.4} |",
            p.exchanged,
            p.swaps,
            if p.swaps == 1 { "" } else { "s" },
            p.cost_exchanged
        );
        let _ = writeln!(s, "| optimal {:?} | {:.4} |", p.optimal, p.cost_optimal);
        let _ = writeln!(
            s,
            "\nImprovement {:.2} %, gap to optimal {:.4}.",
            100.0 * p.improvement_ratio,
            p.gap_to_optimal
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_invariants() {
        let r = table1_report(20, 7).expect("ok");
        assert!(r.fixed.after >= r.fixed.before);
        assert!(r.random.after.mean >= r.random.before.mean);
        assert!(r.random.gain.min >= 0.0);
        assert!(r.random.before.ci95_low <= r.random.before.mean);
        assert!(r.random.before.mean <= r.random.before.ci95_high);
        let p = &r.pairwise;
        assert!(p.cost_optimal <= p.cost_exchanged + 1e-12);
        assert!(p.cost_exchanged <= p.cost_initial);
        assert_eq!(p.swaps, 1);
        assert!(p.cost_exchanged < p.cost_initial);
        assert!(p.gap_to_optimal.abs() < 1e-12);
        let md = r.to_markdown();
        eprintln!("{md}");
        assert!(md.contains("## (a)") && md.contains("## (b)") && md.contains("## (c)"));
        assert_eq!(md, table1_markdown(20, 7).expect("ok"));
        assert!(table1_report(0, 7).is_err());
    }
}

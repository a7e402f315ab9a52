//! The mothership's pure algorithm core (paper §3.2, Algorithm 1): guidance, never motor commands.
//!
//! Everything here is sans-IO and deterministic. Positions are VMAS 2-D
//! ([`laei_transforms::VmasPos`], VMAS units); randomness comes only from a caller-provided,
//! seeded [`rand_chacha::ChaCha8Rng`]. Bad input (non-finite positions, `r ≤ 0`, `k = 0`,
//! malformed assignments, …) is reported as a [`MothershipError`]; nothing here panics on input.
//!
//! | module | paper | what |
//! | --- | --- | --- |
//! | [`assign`] | §3.2.1, eq. (1)–(2), eq. for `π*` | total cost, pairwise-exchange refinement (`C_swap + ε < C_cur`), travel-optimal assignment (JV via `lsap`), brute force for tests |
//! | [`coverage`] | §3.2.3, Coverage eq. | `Coverage(P, D, r)` (grid-bucketed and brute force), candidate point sampling |
//! | [`kmeans`] | §3.2.3 | 2-D k-means (k-means++ init, Lloyd, empty-cluster repair) |
//! | [`recovery`] | §3.2.3, Table 1 | the whole fault-aware recovery: candidates → k-means → perturbation → optimal assignment |
//! | [`eta`] | §3.2.2 | the η vector and the documented rule table |
//! | [`table1`] | §4.2, Table 1 | the 5 → 4 example and the mean over random failure cases |
//! | [`report`] | §4.2, Table 1 | the Table 1 report (markdown + plain numbers) with the pairwise-exchange example |
//!
//! Algorithm 1's loop maps onto this crate as: failure detected → [`recovery::recover`] then
//! [`eta::recommend`] with `recovering = true`; otherwise [`assign::pairwise_exchange`] with
//! `ε = η.tau_reassign` and [`eta::recommend`]. Failure detection, transport and the backup
//! supervisor live in the shell, not here.

pub mod admin;
pub mod admin_serve;
pub mod assign;
pub mod coverage;
pub mod daemon;
pub mod eta;
mod grid;
pub mod journal;
pub mod kmeans;
pub mod map;
pub mod recovery;
pub mod report;
pub mod status;
pub mod supervisor;
pub mod table1;
pub mod timing;
mod tracker;

pub use assign::{
    ExchangeStats, MAX_EXCHANGE_ROUNDS, brute_force_assignment, optimal_assignment,
    optimal_partial_assignment, pairwise_exchange, pairwise_exchange_capped,
    pairwise_exchange_round, total_cost,
};
pub use coverage::{CandidateSampling, candidate_points, coverage, coverage_brute_force};
pub use eta::{Eta, EtaBounds, UavContext, recommend, recommend_with_bounds};
pub use kmeans::{KMeansParams, KMeansResult, kmeans};
pub use laei_transforms::VmasPos;
pub use recovery::{RecoveryParams, RecoveryPlan, RecoveryStart, recover};
pub use report::{
    CaseStats, PairwiseExample, RandomCasesSummary, Table1Report, pairwise_example,
    table1_markdown, table1_report,
};
pub use table1::{
    FailureCase, FailureCaseSummary, Table1Row, mean_over_random_failure_cases,
    random_failure_cases, table1_5_to_4,
};

/// Invalid input to one of the mothership algorithms.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MothershipError {
    /// A position (UAV, goal or candidate point) has a NaN or infinite coordinate.
    #[error("{what}[{index}] is not a finite position")]
    NonFinitePosition { what: &'static str, index: usize },
    /// A scalar parameter is out of its documented domain (NaN, infinite, ≤ 0 where it must be > 0, …).
    #[error("parameter {name} = {value} is invalid: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// k-means asked for zero clusters.
    #[error("k-means needs k ≥ 1 clusters")]
    ZeroClusters,
    /// k-means asked for more clusters than there are points.
    #[error("k-means with k = {k} needs at least k points, got {points}")]
    TooFewPoints { k: usize, points: usize },
    /// An input set that must not be empty is empty.
    #[error("{0} must not be empty")]
    Empty(&'static str),
    /// Every UAV needs its own goal, but there are fewer goals than UAVs.
    #[error("{uavs} UAVs need at least as many distinct goals, got {goals}")]
    TooFewGoals { uavs: usize, goals: usize },
    /// The assignment vector does not have one entry per UAV.
    #[error("assignment has {got} entries, expected one per UAV ({expected})")]
    AssignmentLength { expected: usize, got: usize },
    /// An assignment entry names a goal that does not exist.
    #[error("UAV {uav} is assigned goal {goal}, but there are only {goals} goals")]
    AssignmentOutOfRange {
        uav: usize,
        goal: usize,
        goals: usize,
    },
    /// Two UAVs are assigned the same goal.
    #[error("goal {goal} is assigned to more than one UAV")]
    AssignmentNotInjective { goal: usize },
    /// A failed-UAV index is out of range or repeated.
    #[error("failed index {index} is out of range or repeated (there are {len} original goals)")]
    BadFailedIndex { index: usize, len: usize },
    /// The assignment solver rejected the cost matrix (should not happen for finite inputs).
    #[error("assignment solver failed: {0}")]
    Solver(String),
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, MothershipError>;

/// Checks that every position is finite; `what` names the slice in the error.
pub(crate) fn check_finite(what: &'static str, ps: &[VmasPos]) -> Result<()> {
    match ps.iter().position(|p| !p.is_finite()) {
        Some(index) => Err(MothershipError::NonFinitePosition { what, index }),
        None => Ok(()),
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MothershipError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

//! The recovery pipeline (§3.2.3), one pairwise-exchange round (§3.2.1) and the optimal
//! assignment for N = 5, 100, 1000 UAVs.
//!
//! * N = 5 runs [`RecoveryParams::default`] unchanged: the Table 1 configuration (2000 candidate
//!   points = 400 per original goal, ≤ 100 Lloyd iterations, 50 perturbation rounds from both
//!   starts), so the N = 5 figure is the cost of the real Table 1 recovery.
//! * N = 100 and 1000 keep the goal density of the 5-UAV scenario (region grows with √N) and
//!   sample 50 candidate points per original goal (5 000 and 50 000 points): each sensing disc
//!   then holds ≈ 50 points and a perturbation step of σ = r/4 sweeps ≈ 5 of them, so the strict
//!   coverage-improvement test still resolves single moves, while the coverage estimate's
//!   standard error stays ≈ 0.2 pp. Lloyd is capped at 20 iterations and the perturbation at 20
//!   rounds (each round is |U'| proposals, so 2 × 20 × 999 ≈ 40 000 proposals at N = 1000).
//!
//! Target: `recover/5` (the Table 1 recovery) under 1 ms. Measured 2026-12-12 on the shared
//! 2-vCPU VM with another build running (medians of six runs, each alternated with one of the
//! previous build, 88e8d9b): `recover/5` 0.67 ms (was 1.53 ms), `recover/100` 13.1 ms (was
//! 18.1 ms), `recover/1000` 621 ms (was 655 ms; about 0.4 s of it is `lsap`), `exchange_round`
//! unchanged (0.39 µs, 306 µs, 32.5 ms). The speed-up changes no result: see
//! `docs/benchmarks.md`.
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use laei_mothership::{
    RecoveryParams, VmasPos, optimal_assignment, pairwise_exchange_round, recover,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

fn layout(rng: &mut ChaCha8Rng, n: usize, half: f64) -> Vec<VmasPos> {
    (0..n)
        .map(|_| VmasPos::new(rng.gen_range(-half..half), rng.gen_range(-half..half)))
        .collect()
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("mothership");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    for n in [5usize, 100, 1000] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        // Region grows with N so the goal density stays that of the 5-UAV scenario.
        let half = (n as f64 / 5.0).sqrt();
        let goals = layout(&mut rng, n, half);
        let uavs = layout(&mut rng, n, half * 1.5);
        let ops: Vec<VmasPos> = uavs[1..].to_vec();
        let params = if n <= 5 {
            RecoveryParams::default()
        } else {
            RecoveryParams {
                sampling: laei_mothership::CandidateSampling::UniformInDiscs { count: 50 * n },
                kmeans: laei_mothership::KMeansParams { max_iters: 20 },
                tries_per_goal: 20,
                ..RecoveryParams::default()
            }
        };
        g.bench_with_input(BenchmarkId::new("recover", n), &n, |b, _| {
            b.iter(|| {
                let mut r = ChaCha8Rng::seed_from_u64(1);
                black_box(recover(&ops, &goals, &[0], &params, &mut r))
            })
        });
        let start: Vec<usize> = (0..n).collect();
        g.bench_with_input(BenchmarkId::new("exchange_round", n), &n, |b, _| {
            b.iter(|| {
                let mut a = start.clone();
                black_box(pairwise_exchange_round(&uavs, &goals, &mut a, 0.05))
            })
        });
        g.bench_with_input(BenchmarkId::new("optimal_assignment", n), &n, |b, _| {
            b.iter(|| black_box(optimal_assignment(&uavs, &goals)))
        });
    }
    g.finish();
}

criterion_group!(recovery, benches);
criterion_main!(recovery);

//! How long the supervisor takes: duration samples summarised as count, median, p99 and max.
//!
//! Sans-IO: the caller measures (the daemon with a monotonic clock, a test with made-up numbers)
//! and feeds [`DurationStats::record`]; nothing here reads a clock. The daemon keeps one per kind
//! of work (a tick of the core, a whole round with its journal writes and sends, one swarm
//! message, one admin request, the period between ticks) and puts the summaries in its JSON
//! summary, so a load test can see whether the rounds stay short as the swarm grows.

use serde::Serialize;
use std::time::Duration;

/// At most this many samples are kept per kind (32 KiB): beyond it the kept ones are a uniform
/// random sample of all (reservoir sampling), so a daemon that runs for days keeps its memory
/// flat and its quantiles unbiased; the count, the sum and the maximum stay exact.
pub const MAX_SAMPLES: usize = 8192;

/// Duration samples of one kind of work, in microseconds.
#[derive(Debug, Clone, Default)]
pub struct DurationStats {
    samples: Vec<u32>,
    count: u64,
    sum_us: u64,
    max_us: u32,
    /// xorshift state for the reservoir (deterministic: no clock, no OS randomness).
    rng: u64,
}

/// The summary of a [`DurationStats`] (all in microseconds; zero when there were no samples).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DurationSummary {
    pub count: u64,
    pub mean_us: f64,
    pub median_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl DurationStats {
    pub fn record(&mut self, d: Duration) {
        let us = u32::try_from(d.as_micros()).unwrap_or(u32::MAX);
        self.count += 1;
        self.sum_us = self.sum_us.saturating_add(u64::from(us));
        self.max_us = self.max_us.max(us);
        if self.samples.len() < MAX_SAMPLES {
            self.samples.push(us);
        } else {
            // Algorithm R: the count-th sample replaces a kept one with probability MAX/count.
            let mut x = if self.rng == 0 {
                0x9E37_79B9_7F4A_7C15
            } else {
                self.rng
            };
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            self.rng = x;
            let j = x % self.count;
            if let Ok(j) = usize::try_from(j)
                && j < MAX_SAMPLES
            {
                self.samples[j] = us;
            }
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn summary(&self) -> DurationSummary {
        if self.count == 0 {
            return DurationSummary::default();
        }
        let mut s = self.samples.clone();
        s.sort_unstable();
        let at = |p: f64| {
            let i = ((s.len() - 1) as f64 * p).round() as usize;
            s.get(i.min(s.len() - 1)).copied().map_or(0.0, f64::from)
        };
        DurationSummary {
            count: self.count,
            mean_us: self.sum_us as f64 / self.count as f64,
            median_us: at(0.5),
            p99_us: at(0.99),
            max_us: f64::from(self.max_us),
        }
    }
}

/// One recovery's cost: the round that planned it (failure detection, k-means, perturbation,
/// assignment) and when it was sent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RecoveryTiming {
    /// Unix time when the round that planned it ended (its guidance was sent by then).
    pub unix_s: f64,
    /// The core's compute time for that round.
    pub compute_us: f64,
    /// The whole round: compute, journal write and sends.
    pub round_us: f64,
}

/// The daemon's timings, for its summary.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    /// `Supervisor::tick` alone (the core's compute).
    pub tick: DurationSummary,
    /// A tick and its outputs: journal writes (fsync) and sends.
    pub round: DurationSummary,
    /// The time between successive ticks (20 ms when the loop keeps up).
    pub tick_period: DurationSummary,
    /// One swarm datagram: decode, `Supervisor::on_message`, outputs.
    pub message: DurationSummary,
    /// One admin request inside the loop: the core's answer and its outputs.
    pub admin: DurationSummary,
    pub recoveries: Vec<RecoveryTiming>,
}

/// The daemon's accumulators behind [`Timings`].
#[derive(Debug, Clone, Default)]
pub struct TimingStats {
    pub tick: DurationStats,
    pub round: DurationStats,
    pub tick_period: DurationStats,
    pub message: DurationStats,
    pub admin: DurationStats,
    pub recoveries: Vec<RecoveryTiming>,
}

impl TimingStats {
    pub fn summary(&self) -> Timings {
        Timings {
            tick: self.tick.summary(),
            round: self.round.summary(),
            tick_period: self.tick_period.summary(),
            message: self.message.summary(),
            admin: self.admin.summary(),
            recoveries: self.recoveries.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_run_keeps_bounded_memory_and_unbiased_quantiles() {
        let mut s = DurationStats::default();
        for k in 0..200_000u64 {
            // A ramp 0..100 ms: the median of everything is 50 ms, not the early samples' 2 ms.
            s.record(Duration::from_micros(k / 2));
        }
        assert_eq!(s.samples.len(), MAX_SAMPLES);
        let m = s.summary();
        assert_eq!(m.count, 200_000);
        assert_eq!(m.max_us, 99_999.0);
        assert!((47_000.0..=53_000.0).contains(&m.median_us), "{m:?}");
        assert!((97_000.0..=100_000.0).contains(&m.p99_us), "{m:?}");
    }

    #[test]
    fn the_summary_has_the_order_statistics_of_the_samples() {
        let mut s = DurationStats::default();
        assert_eq!(s.summary(), DurationSummary::default());
        for us in 1..=100u64 {
            s.record(Duration::from_micros(us));
        }
        let m = s.summary();
        assert_eq!(m.count, 100);
        assert_eq!(m.max_us, 100.0);
        assert!((m.mean_us - 50.5).abs() < 1e-9);
        assert!((50.0..=51.0).contains(&m.median_us));
        assert!((98.0..=100.0).contains(&m.p99_us));
    }

    #[test]
    fn a_huge_duration_saturates_instead_of_wrapping() {
        let mut s = DurationStats::default();
        s.record(Duration::from_secs(1 << 40));
        assert_eq!(s.summary().max_us, f64::from(u32::MAX));
    }
}

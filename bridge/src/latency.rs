//! A constant-memory latency histogram (log-spaced buckets, 5 % wide, 1 µs to ~17 min): the
//! daemon's loop latency over a minute and over the whole run, with no growth however long it
//! flies.

use std::time::Duration;

const BUCKETS: usize = 432;
const GROWTH: f64 = 1.05;
/// `GROWTH.ln()`, which `f64::ln` cannot give in a `const`: the daemon records twice a period.
const LN_GROWTH: f64 = 0.048_790_164_169_432_0;

#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    total: u64,
    max_us: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS],
            total: 0,
            max_us: 0,
        }
    }
}

fn bucket(us: u64) -> usize {
    if us <= 1 {
        return 0;
    }
    ((us as f64).ln() / LN_GROWTH)
        .ceil()
        .min((BUCKETS - 1) as f64) as usize
}

fn upper_us(b: usize) -> u64 {
    GROWTH.powi(b as i32).ceil() as u64
}

impl LatencyHistogram {
    pub fn record(&mut self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        self.counts[bucket(us)] += 1;
        self.total += 1;
        self.max_us = self.max_us.max(us);
    }

    pub fn count(&self) -> u64 {
        self.total
    }

    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    /// The `q` quantile (0..=1) in µs, as its bucket's upper bound (≤ 5 % above the truth, never
    /// above the maximum); 0 when empty.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return upper_us(b).min(self.max_us);
            }
        }
        self.max_us
    }

    pub fn clear(&mut self) {
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.total = 0;
        self.max_us = 0;
    }
}

/// Quantiles of a histogram for a summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LatencySummary {
    pub samples: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
}

impl From<&LatencyHistogram> for LatencySummary {
    fn from(h: &LatencyHistogram) -> Self {
        Self {
            samples: h.count(),
            p50_us: h.quantile_us(0.5),
            p99_us: h.quantile_us(0.99),
            max_us: h.max_us(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_growth_constant_is_its_logarithm() {
        assert!((LN_GROWTH - GROWTH.ln()).abs() < 1e-15);
    }
    use proptest::prelude::*;

    proptest! {
        /// Against the sorted samples: the reported quantile is within one bucket (5 %) above the
        /// exact one, and never below it.
        #[test]
        fn quantiles_match_sorting_within_a_bucket(
            mut xs in proptest::collection::vec(0u64..5_000_000, 1..400),
            q in 0.0f64..=1.0,
        ) {
            let mut h = LatencyHistogram::default();
            for &x in &xs {
                h.record(Duration::from_micros(x));
            }
            xs.sort_unstable();
            let rank = ((q * xs.len() as f64).ceil() as usize).max(1);
            let exact = xs[rank - 1];
            let got = h.quantile_us(q);
            prop_assert!(got >= exact, "q {q}: {got} < exact {exact}");
            prop_assert!(got as f64 <= (exact.max(1) as f64) * GROWTH + 1.0, "q {q}: {got} vs {exact}");
            prop_assert_eq!(h.max_us(), *xs.last().unwrap_or(&0));
        }
    }

    #[test]
    fn empty_and_cleared_histograms_report_zero() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.99), 0);
        h.record(Duration::from_millis(3));
        assert_eq!(h.count(), 1);
        h.clear();
        assert_eq!(LatencySummary::from(&h), LatencySummary::default());
    }
}

//! `laei scale`'s measurements of one N (`Row`) and their parts, as `OUT/summary.json` keeps them:
//! what `scale` measures and `scale_plot` reports.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Latency samples of one kind, in milliseconds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Latency {
    pub count: usize,
    pub failures: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    pub fn of(samples: &[f64], failures: usize) -> Self {
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        let p = |q| crate::stats::percentile(&s, q);
        Self {
            count: s.len(),
            failures,
            median_ms: p(0.5),
            p99_ms: p(0.99),
            max_ms: p(1.0),
        }
    }
}

/// CPU (% of one core over the process's life) and peak RSS (MB) of one kind of process.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Usage {
    pub processes: usize,
    /// Summed over the processes of this kind.
    pub cpu_pct_sum: f64,
    pub cpu_pct_max: f64,
    pub peak_rss_mb_sum: f64,
    pub peak_rss_mb_max: f64,
}

/// One N's figures.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Row {
    pub uavs: usize,
    pub obstacles: usize,
    pub arena_side: f64,
    pub controller: String,
    /// The demo's own verdict (every survivor at its goal, no collision, recovery done).
    pub ok: bool,
    pub survivors: usize,
    pub reached: usize,
    /// From the first take-off to the last survivor at its goal (s).
    pub completion_s: Option<f64>,
    pub wall_s: f64,
    pub collisions: u64,
    pub min_separation_m: Option<f64>,
    pub killed_uav: Option<u32>,
    pub kill_at_s: Option<f64>,
    /// Kill → the primary declared the UAV failed (s); includes `state_timeout_s`.
    pub kill_to_detect_s: Option<f64>,
    /// Kill → the round that planned and sent the recovery ended (s).
    pub kill_to_recovery_s: Option<f64>,
    /// That round's compute in the supervisor core (ms).
    pub recovery_compute_ms: Option<f64>,
    /// The primary's timings (`MothershipSummary::timing`): tick, round, message, admin (µs).
    pub supervisor: serde_json::Value,
    pub console_api: Latency,
    pub console_cli: Latency,
    /// By kind: mothership-primary, mothership-backup, mock-px4, bridge, demo (relay + watcher).
    pub usage: BTreeMap<String, Usage>,
    /// The most RSS of all these processes at once (MB).
    pub peak_total_rss_mb: f64,
    pub load_avg_1m_before: Option<f64>,
    /// Datagrams the kernel dropped at the demo's swarm relay (it fell behind): the harness's
    /// limit on this machine, not the swarm's.
    #[serde(default)]
    pub relay_kernel_drops: Option<u64>,
}

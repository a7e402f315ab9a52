//! Controllers side by side over many scenarios: the same seeds, the same mock world, the same
//! ground-truth metrics, one row per (scenario, controller).

use crate::{SimError, SimOptions, evaluate, fly};
use laei_config::Fleet;
use serde::Serialize;

/// One scenario flown by one controller.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// `None` is the base fleet itself (the canonical scenario).
    pub seed: Option<u64>,
    pub controller: String,
    /// Every UAV reached its goal and the fleet landed.
    pub all_reached: bool,
    pub reached: usize,
    pub uavs: usize,
    pub collisions: u64,
    /// Seconds from the first take-off until the last UAV reached its goal.
    pub completion_s: Option<f64>,
    /// Mean path length per UAV (m).
    pub mean_path_m: f64,
    /// Smallest centre-to-centre distance between two UAVs (m).
    pub min_separation_m: Option<f64>,
    pub min_obstacle_clearance_m: Option<f64>,
}

impl Run {
    /// Reached every goal with no collision.
    pub fn clean(&self) -> bool {
        self.all_reached && self.collisions == 0
    }
}

/// Flies `fleet` with `opts` and reduces it to a [`Run`].
pub fn run(
    fleet: &Fleet,
    seed: Option<u64>,
    controller: &str,
    opts: &SimOptions,
) -> Result<Run, SimError> {
    let out = fly(fleet, opts)?;
    let m = evaluate(fleet, &out.report);
    let min = |it: &mut dyn Iterator<Item = f64>| it.reduce(f64::min);
    let reached = m.iter().filter(|u| u.reached).count();
    Ok(Run {
        seed,
        controller: controller.to_string(),
        all_reached: out.finished && reached == m.len(),
        reached,
        uavs: m.len(),
        collisions: m.iter().map(|u| u.collisions).sum(),
        completion_s: if reached == m.len() {
            m.iter().filter_map(|u| u.time_s).reduce(f64::max)
        } else {
            None
        },
        mean_path_m: m.iter().map(|u| u.path_length_m).sum::<f64>() / m.len().max(1) as f64,
        min_separation_m: min(&mut m.iter().filter_map(|u| u.min_separation_m)),
        min_obstacle_clearance_m: min(&mut m.iter().filter_map(|u| u.min_obstacle_clearance_m)),
    })
}

/// Aggregates per controller.
#[derive(Debug, Clone, Serialize)]
pub struct Totals {
    pub controller: String,
    pub runs: usize,
    pub clean: usize,
    pub all_reached: usize,
    pub collisions: u64,
    pub mean_completion_s: Option<f64>,
    pub mean_path_m: f64,
    pub min_separation_m: Option<f64>,
}

pub fn totals(runs: &[Run]) -> Vec<Totals> {
    let mut names: Vec<&str> = Vec::new();
    for r in runs {
        if !names.contains(&r.controller.as_str()) {
            names.push(&r.controller);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let rs: Vec<&Run> = runs.iter().filter(|r| r.controller == name).collect();
            let times: Vec<f64> = rs.iter().filter_map(|r| r.completion_s).collect();
            Totals {
                controller: name.to_string(),
                runs: rs.len(),
                clean: rs.iter().filter(|r| r.clean()).count(),
                all_reached: rs.iter().filter(|r| r.all_reached).count(),
                collisions: rs.iter().map(|r| r.collisions).sum(),
                mean_completion_s: (!times.is_empty())
                    .then(|| times.iter().sum::<f64>() / times.len() as f64),
                mean_path_m: rs.iter().map(|r| r.mean_path_m).sum::<f64>() / rs.len().max(1) as f64,
                min_separation_m: rs
                    .iter()
                    .filter_map(|r| r.min_separation_m)
                    .reduce(f64::min),
            }
        })
        .collect()
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.digits$}"))
}

/// The table as markdown: one line per controller.
pub fn markdown(totals: &[Totals]) -> String {
    let mut s = String::from(
        "| controller | scenarios | all goals, 0 collisions | all goals | collisions | mean completion (s) | mean path per UAV (m) | min separation (m) |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for t in totals {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} | {} |\n",
            t.controller,
            t.runs,
            t.clean,
            t.all_reached,
            t.collisions,
            opt(t.mean_completion_s, 1),
            t.mean_path_m,
            opt(t.min_separation_m, 2),
        ));
    }
    s
}

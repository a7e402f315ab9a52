//! Table 2 over many scenarios: per method and metric the mean and its 95 % confidence interval
//! (Student's t on the per-scenario values), plus how many runs completed and were clean.

use crate::episode::Episode;
use serde::Serialize;

/// Mean and 95 % confidence half-width of `xs` (Student's t with n − 1 degrees of freedom;
/// the half-width is 0 for a single value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub mean: f64,
    pub half_width: f64,
    pub n: usize,
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom (exact table to 30, then the
/// Cornish–Fisher expansion, within 1e-3 of the exact value).
pub fn t975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        d if d <= 30 => TABLE[d - 1],
        d => {
            let z: f64 = 1.959_964;
            let n = d as f64;
            z + (z.powi(3) + z) / (4.0 * n)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
        }
    }
}

impl Estimate {
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                half_width: f64::NAN,
                n,
            };
        }
        let mean = xs.iter().sum::<f64>() / n as f64;
        let half_width = if n < 2 {
            0.0
        } else {
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            t975(n - 1) * (var / n as f64).sqrt()
        };
        Self {
            mean,
            half_width,
            n,
        }
    }

    pub fn show(&self, digits: usize) -> String {
        if self.n == 0 || !self.mean.is_finite() {
            "–".to_string()
        } else if self.n == 1 {
            format!("{:.digits$}", self.mean)
        } else {
            format!("{:.digits$} ± {:.digits$}", self.mean, self.half_width)
        }
    }
}

/// One method's row.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub method: String,
    pub runs: usize,
    pub completed: usize,
    /// Completed with no collision.
    pub clean: usize,
    pub collisions: Estimate,
    pub steps: Estimate,
    pub coverage: Estimate,
    pub efficiency: Estimate,
    pub min_separation: Estimate,
}

/// Rows in the order the methods first appear.
pub fn rows(episodes: &[Episode]) -> Vec<Row> {
    let mut names: Vec<&str> = Vec::new();
    for e in episodes {
        if !names.contains(&e.method.as_str()) {
            names.push(&e.method);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let es: Vec<&Episode> = episodes.iter().filter(|e| e.method == name).collect();
            let of = |f: &dyn Fn(&Episode) -> f64| {
                Estimate::of(&es.iter().map(|e| f(e)).collect::<Vec<_>>())
            };
            Row {
                method: name.to_string(),
                runs: es.len(),
                completed: es.iter().filter(|e| e.completed).count(),
                clean: es
                    .iter()
                    .filter(|e| e.completed && e.collisions() == 0)
                    .count(),
                collisions: of(&|e| f64::from(e.collisions())),
                steps: of(&|e| f64::from(e.steps)),
                coverage: of(&|e| e.coverage),
                efficiency: of(&|e| e.efficiency),
                min_separation: of(&|e| e.min_separation),
            }
        })
        .collect()
}

/// Table 2 as markdown: metrics as rows, methods as columns (the paper's layout).
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from("| metric |");
    for r in rows {
        s.push_str(&format!(" {} |", r.method));
    }
    s.push_str("\n| --- |");
    for _ in rows {
        s.push_str(" ---: |");
    }
    s.push('\n');
    let line = |s: &mut String, label: &str, f: &dyn Fn(&Row) -> String| {
        s.push_str(&format!("| {label} |"));
        for r in rows {
            s.push_str(&format!(" {} |", f(r)));
        }
        s.push('\n');
    };
    line(&mut s, "collisions", &|r| r.collisions.show(2));
    line(&mut s, "completion (steps)", &|r| r.steps.show(1));
    line(&mut s, "coverage (units²)", &|r| r.coverage.show(2));
    line(&mut s, "efficiency", &|r| r.efficiency.show(4));
    line(&mut s, "completed", &|r| {
        format!("{}/{}", r.completed, r.runs)
    });
    line(&mut s, "completed, 0 collisions", &|r| {
        format!("{}/{}", r.clean, r.runs)
    });
    line(&mut s, "min separation (units)", &|r| {
        r.min_separation.show(3)
    });
    s
}

/// One method against a reference method on the same scenarios: per metric the mean of the
/// per-scenario difference (reference − method) and its 95 % interval, so "better" is a
/// statement about the same runs, not about two means with overlapping spreads.
#[derive(Debug, Clone, Serialize)]
pub struct Paired {
    pub reference: String,
    pub method: String,
    /// Scenarios both flew.
    pub pairs: usize,
    pub collisions: Estimate,
    pub steps: Estimate,
    pub efficiency: Estimate,
}

impl Estimate {
    /// The interval lies wholly below zero.
    pub fn below_zero(&self) -> bool {
        self.n >= 2 && self.mean + self.half_width < 0.0
    }
    /// The interval lies wholly above zero.
    pub fn above_zero(&self) -> bool {
        self.n >= 2 && self.mean - self.half_width > 0.0
    }
}

/// `reference` against every other method, scenario by scenario (matched by scenario name and
/// seed), in the order the methods first appear.
pub fn paired(episodes: &[Episode], reference: &str) -> Vec<Paired> {
    let key = |e: &Episode| (e.scenario.clone(), e.seed);
    let refs: std::collections::BTreeMap<_, &Episode> = episodes
        .iter()
        .filter(|e| e.method == reference)
        .map(|e| (key(e), e))
        .collect();
    let mut names: Vec<&str> = Vec::new();
    for e in episodes {
        if e.method != reference && !names.contains(&e.method.as_str()) {
            names.push(&e.method);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let pairs: Vec<(&Episode, &Episode)> = episodes
                .iter()
                .filter(|e| e.method == name)
                .filter_map(|e| Some((*refs.get(&key(e))?, e)))
                .collect();
            let diff = |f: &dyn Fn(&Episode) -> f64| {
                Estimate::of(&pairs.iter().map(|(r, m)| f(r) - f(m)).collect::<Vec<_>>())
            };
            Paired {
                reference: reference.to_string(),
                method: name.to_string(),
                pairs: pairs.len(),
                collisions: diff(&|e| f64::from(e.collisions())),
                steps: diff(&|e| f64::from(e.steps)),
                efficiency: diff(&|e| e.efficiency),
            }
        })
        .collect()
}

/// The paired differences as markdown: one row per method, each cell the mean difference ± its
/// 95 % interval and which side wins when the interval excludes zero (fewer collisions, fewer
/// steps and more efficiency are better).
pub fn paired_markdown(rows: &[Paired]) -> String {
    let Some(first) = rows.first() else {
        return String::new();
    };
    let r = &first.reference;
    let mut s = format!(
        "| {r} − method | pairs | collisions | completion (steps) | efficiency |\n| --- | ---: | ---: | ---: | ---: |\n"
    );
    let cell = |e: &Estimate, digits: usize, lower_better: bool, m: &str| {
        let better = if lower_better {
            e.below_zero()
        } else {
            e.above_zero()
        };
        let worse = if lower_better {
            e.above_zero()
        } else {
            e.below_zero()
        };
        let verdict = if better {
            format!(" ({r} better)")
        } else if worse {
            format!(" ({m} better)")
        } else {
            " (no difference shown)".to_string()
        };
        format!("{}{verdict}", e.show(digits))
    };
    for p in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            p.method,
            p.pairs,
            cell(&p.collisions, 2, true, &p.method),
            cell(&p.steps, 1, true, &p.method),
            cell(&p.efficiency, 4, false, &p.method),
        ));
    }
    s
}

/// One line per episode.
pub fn csv(episodes: &[Episode]) -> String {
    let mut s = String::from(
        "scenario,seed,method,completed,steps,collisions_uav,collisions_obstacle,coverage,efficiency,min_separation,min_obstacle_clearance,mean_path_length,goal_changes\n",
    );
    for e in episodes {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.4},{:.6},{:.4},{:.4},{:.4},{}\n",
            e.scenario,
            e.seed.map_or(String::new(), |s| s.to_string()),
            e.method,
            e.completed,
            e.steps,
            e.collisions_uav,
            e.collisions_obstacle,
            e.coverage,
            e.efficiency,
            e.min_separation,
            e.min_obstacle_clearance,
            e.mean_path_length,
            e.goal_changes
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_a_known_sample() {
        let e = Estimate::of(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!((e.mean - 3.0).abs() < 1e-12);
        // s = sqrt(2.5), t(4) = 2.776: 2.776·sqrt(2.5/5) = 1.963
        assert!((e.half_width - 1.963).abs() < 1e-3, "{}", e.half_width);
        assert_eq!(Estimate::of(&[7.0]).half_width, 0.0);
        assert!(Estimate::of(&[]).mean.is_nan());
        // The expansion joins the table smoothly and tends to z.
        assert!((t975(31) - 2.040).abs() < 1e-3);
        assert!((t975(99) - 1.984).abs() < 1e-3);
        assert!((t975(100_000) - 1.960).abs() < 1e-3);
    }

    fn ep(method: &str, seed: u64, steps: u32, efficiency: f64) -> Episode {
        Episode {
            method: method.into(),
            scenario: format!("seed {seed}"),
            seed: Some(seed),
            completed: true,
            steps,
            collisions_uav: 0,
            collisions_obstacle: 0,
            coverage: efficiency * f64::from(steps),
            efficiency,
            min_separation: 1.0,
            min_obstacle_clearance: 1.0,
            mean_path_length: 1.0,
            goal_changes: 0,
            notes: Vec::new(),
            supervisor_events: Vec::new(),
            remote: None,
            tracks: Vec::new(),
        }
    }

    #[test]
    fn paired_differences_are_taken_scenario_by_scenario() {
        // B is 10 steps slower than A on every scenario, though the scenarios' own spread (100
        // steps) would hide it in two unpaired means.
        let mut eps = Vec::new();
        for seed in 1..=5u64 {
            let base = 100 * seed as u32;
            eps.push(ep("A", seed, base, 0.02));
            eps.push(ep("B", seed, base + 10, 0.02));
        }
        // A scenario only B flew is not a pair.
        eps.push(ep("B", 9, 1, 0.02));
        let p = paired(&eps, "A");
        assert_eq!(p.len(), 1);
        assert_eq!((p[0].method.as_str(), p[0].pairs), ("B", 5));
        assert!((p[0].steps.mean + 10.0).abs() < 1e-12);
        assert_eq!(p[0].steps.half_width, 0.0);
        assert!(paired_markdown(&p).contains("(A better)"));
        // The same values brute force: unpaired means overlap.
        let a = Estimate::of(&[100.0, 200.0, 300.0, 400.0, 500.0]);
        let b = Estimate::of(&[110.0, 210.0, 310.0, 410.0, 510.0]);
        assert!(a.mean + a.half_width > b.mean - b.half_width);
    }
}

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
}

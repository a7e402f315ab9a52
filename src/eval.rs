//! `laei eval`: the controllers side by side on the canonical scenario and on random ones, in
//! process (the bridge cores flying the mock PX4 world on a virtual clock).

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use laei_config::Fleet;
use laei_sim::SimOptions;
use laei_sim::compare::{self, Run};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The base fleet (UAVs, tuning, the canonical scenario).
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// Random scenarios of the same kind, seeds 1..=N (as `laei demo --seed`).
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// The learned model directory (default: the fleet file's [policy] model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Where results.csv, results.md and summary.json go.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let base = Fleet::load(&a.fleet)?;
    let model = crate::model_dir(&a.fleet, &base, a.model.as_deref());
    let policy = crate::load_policy(&model)?.model();
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    let scenarios: Vec<(Option<u64>, Fleet)> = std::iter::once((None, base.clone()))
        .chain((1..=a.seeds).map(|s| (Some(s), laei_sim::scenario::random_fleet(&base, s))))
        .collect();
    let controllers: [(&str, Option<laei_policy::Model>); 2] =
        [("policy", Some(policy)), ("fallback", None)];
    let pb = ProgressBar::new((scenarios.len() * controllers.len()) as u64);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut runs: Vec<Run> = Vec::new();
    for (seed, fleet) in &scenarios {
        for (name, policy) in &controllers {
            pb.set_message(format!(
                "{name} on {}",
                seed.map_or("canonical".to_string(), |s| format!("seed {s}"))
            ));
            let opts = SimOptions {
                policy: policy.clone(),
                ..Default::default()
            };
            runs.push(compare::run(fleet, *seed, name, &opts)?);
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let totals = compare::totals(&runs);
    let table = compare::markdown(&totals);
    println!(
        "{} scenarios (canonical + seeds 1..={}), model {}:\n",
        scenarios.len(),
        a.seeds,
        model.display()
    );
    println!("{table}");
    for r in runs.iter().filter(|r| !r.clean()) {
        println!(
            "  not clean: {} on {}: {}/{} goals, {} collisions",
            r.controller,
            r.seed
                .map_or("canonical".to_string(), |s| format!("seed {s}")),
            r.reached,
            r.uavs,
            r.collisions
        );
    }
    let mut csv = String::from(
        "scenario,controller,all_reached,reached,uavs,collisions,completion_s,mean_path_m,min_separation_m,min_obstacle_clearance_m\n",
    );
    let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    for r in &runs {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{},{}\n",
            r.seed.map_or("canonical".to_string(), |s| s.to_string()),
            r.controller,
            r.all_reached,
            r.reached,
            r.uavs,
            r.collisions,
            o(r.completion_s),
            r.mean_path_m,
            o(r.min_separation_m),
            o(r.min_obstacle_clearance_m)
        ));
    }
    let write = |name: &str, data: &[u8]| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, data).with_context(|| format!("write {}", p.display()))
    };
    write("results.csv", csv.as_bytes())?;
    write("results.md", table.as_bytes())?;
    write(
        "summary.json",
        &serde_json::to_vec_pretty(&serde_json::json!({
            "model": model.display().to_string(),
            "totals": totals,
            "runs": runs,
        }))?,
    )?;
    println!(
        "\nwrote {}/results.csv, results.md, summary.json",
        a.out.display()
    );
    Ok(())
}

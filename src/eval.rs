//! `laei eval`: the paper's Table 2 — six methods, four metrics — on the canonical scenario and
//! on `--seeds N` random ones, in the training scenario's 2-D world (see `laei_sim::episode`),
//! plus the canonical scenario with one UAV lost mid-mission. Writes `results.csv`,
//! `table2.md`, `summary.json` and the figures.

use crate::eval_plot::{self, CoveragePanel};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use laei_config::Fleet;
use laei_mothership::supervisor::SupervisorEvent;
use laei_policy::Model;
use laei_sim::episode::{self, Episode, EpisodeOptions, Scenario};
use laei_sim::methods::astar::AStar;
use laei_sim::methods::gwo::Gwo;
use laei_sim::methods::learned::Learned;
use laei_sim::methods::orca::Orca;
use laei_sim::methods::{Method, NAMES};
use laei_sim::table2::{self, Row};
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The base fleet: the canonical scenario, the UAVs, η, the supervisor's settings.
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// Random scenarios of the same kind, seeds 1..=N (as `laei demo --seed`).
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// The LAEI model directory (default: the fleet file's [policy] model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The PPO baseline's model directory (default: `ppo` beside the LAEI model).
    #[arg(long)]
    pub ppo_model: Option<PathBuf>,
    /// Only these methods (comma-separated, of GWO, A*, IG-A*, ORCA, PPO, LAEI).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Steps before a run counts as not completed (each step is 0.1 s).
    #[arg(long, default_value_t = 400)]
    pub max_steps: u32,
    /// Sensing radius of the coverage metric (units).
    #[arg(long, default_value_t = 0.1)]
    pub sensing_r: f64,
    /// The failure case: this UAV (fleet id) is lost …
    #[arg(long, default_value_t = 3)]
    pub fail_uav: u32,
    /// … at this step of the canonical scenario.
    #[arg(long, default_value_t = 40)]
    pub fail_step: u32,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where the results and figures go.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

fn make(name: &str, laei: &Model, ppo: &Model, sensing_r: f64) -> Result<Box<dyn Method + Send>> {
    Ok(match name {
        "GWO" => Box::new(Gwo::new()),
        "A*" => Box::new(AStar::new()),
        "IG-A*" => Box::new(AStar::information_gain(sensing_r)),
        "ORCA" => Box::new(Orca::new()),
        "PPO" => Box::new(Learned::ppo(ppo.clone())),
        "LAEI" => Box::new(Learned::laei(laei.clone())),
        other => bail!("unknown method {other:?}: choose from {}", NAMES.join(", ")),
    })
}

/// One job: a scenario (index) flown by a method, maybe with the failure.
struct Job {
    scenario: usize,
    method: String,
    failure: bool,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let base = Fleet::load(&a.fleet)?;
    let laei_dir = crate::model_dir(&a.fleet, &base, a.model.as_deref());
    let ppo_dir = a.ppo_model.clone().unwrap_or_else(|| {
        laei_dir
            .parent()
            .map_or_else(|| PathBuf::from("ppo"), |p| p.join("ppo"))
    });
    let laei = crate::load_policy(&laei_dir)?.model();
    let ppo = crate::load_policy(&ppo_dir)?.model();
    if !(a.sensing_r.is_finite() && a.sensing_r > 0.0) {
        bail!("--sensing-r must be a positive number, not {}", a.sensing_r);
    }
    if a.max_steps == 0 {
        bail!("--max-steps must be at least 1");
    }
    let methods: Vec<String> = if a.methods.is_empty() {
        NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        a.methods.clone()
    };
    for m in &methods {
        make(m, &laei, &ppo, a.sensing_r)?;
    }
    let fail_index = base
        .uavs
        .iter()
        .position(|u| u.id == a.fail_uav)
        .with_context(|| format!("--fail-uav {}: the fleet has no such UAV", a.fail_uav))?;
    let physics = laei.metadata().physics;
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    let scenarios: Vec<Scenario> =
        std::iter::once(Scenario::new(base.clone(), None, physics))
            .chain((1..=a.seeds).map(|s| {
                Scenario::new(laei_sim::scenario::random_fleet(&base, s), Some(s), physics)
            }))
            .collect();
    let mut jobs: Vec<Job> = Vec::new();
    for (k, _) in scenarios.iter().enumerate() {
        for m in &methods {
            jobs.push(Job {
                scenario: k,
                method: m.clone(),
                failure: false,
            });
        }
    }
    for m in &methods {
        jobs.push(Job {
            scenario: 0,
            method: m.clone(),
            failure: true,
        });
    }
    let pb = ProgressBar::new(jobs.len() as u64);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} ({elapsed}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let started = std::time::Instant::now();
    let next = Mutex::new(0usize);
    let results: Mutex<Vec<(usize, Episode)>> = Mutex::new(Vec::new());
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let k = {
                        let Ok(mut n) = next.lock() else { return };
                        let k = *n;
                        *n += 1;
                        k
                    };
                    let Some(job) = jobs.get(k) else { return };
                    if failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                        return;
                    }
                    let scn = &scenarios[job.scenario];
                    let opts = EpisodeOptions {
                        max_steps: a.max_steps,
                        sensing_r: a.sensing_r,
                        failure: job.failure.then_some((fail_index, a.fail_step)),
                    };
                    let outcome = make(&job.method, &laei, &ppo, a.sensing_r).and_then(|mut m| {
                        episode::run(scn, m.as_mut(), &opts)
                            .with_context(|| format!("{} on {}", job.method, scn.name))
                    });
                    match outcome {
                        Ok(ep) => {
                            if let Ok(mut r) = results.lock() {
                                r.push((k, ep));
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                *f = Some(e);
                            }
                            return;
                        }
                    }
                    pb.set_message(format!("{} on {}", job.method, scn.name));
                    pb.inc(1);
                }
            });
        }
    });
    pb.finish_and_clear();
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let mut all = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker panicked"))?;
    all.sort_by_key(|(k, _)| *k);
    let wall = started.elapsed().as_secs_f64();
    let mut runs: Vec<Episode> = Vec::new();
    let mut failed_runs: Vec<Episode> = Vec::new();
    for (k, e) in all {
        if jobs[k].failure {
            failed_runs.push(e);
        } else {
            runs.push(e);
        }
    }
    let canonical: Vec<Episode> = runs.iter().filter(|e| e.seed.is_none()).cloned().collect();
    let seeded: Vec<Episode> = runs.iter().filter(|e| e.seed.is_some()).cloned().collect();
    let rows_canonical = table2::rows(&canonical);
    let rows_seeds = table2::rows(&seeded);
    let rows_failure = table2::rows(&failed_runs);
    let report = report_markdown(
        &a,
        &rows_canonical,
        &rows_seeds,
        &rows_failure,
        wall,
        threads,
    );
    println!("{report}");
    let write = |name: &str, data: &[u8]| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, data).with_context(|| format!("write {}", p.display()))
    };
    let mut every: Vec<Episode> = runs.clone();
    every.extend(failed_runs.iter().cloned());
    write("results.csv", table2::csv(&every).as_bytes())?;
    write("table2.md", report.as_bytes())?;
    let strip = |es: &[Episode]| -> Vec<serde_json::Value> {
        es.iter()
            .map(|e| {
                let mut v = serde_json::to_value(e).unwrap_or_default();
                if let Some(o) = v.as_object_mut() {
                    o.remove("tracks");
                }
                v
            })
            .collect()
    };
    write(
        "summary.json",
        &serde_json::to_vec_pretty(&serde_json::json!({
            "laei_model": laei_dir.display().to_string(),
            "ppo_model": ppo_dir.display().to_string(),
            "seeds": a.seeds,
            "max_steps": a.max_steps,
            "sensing_r": a.sensing_r,
            "failure": { "uav": a.fail_uav, "step": a.fail_step },
            "wall_s": wall,
            "threads": threads,
            "canonical": rows_canonical,
            "seeds_table": rows_seeds,
            "failure_table": rows_failure,
            "canonical_runs": strip(&canonical),
            "failure_runs": failed_runs,
            "seed_runs": strip(&seeded),
        }))?,
    )?;
    let by_method = |es: &[Episode]| -> Vec<Episode> {
        methods
            .iter()
            .filter_map(|m| es.iter().find(|e| &e.method == m).cloned())
            .collect()
    };
    let canon = by_method(&canonical);
    eval_plot::trajectories(
        &a.out.join("trajectories"),
        &scenarios[0],
        &canon.iter().collect::<Vec<_>>(),
    )?;
    let failed = by_method(&failed_runs);
    eval_plot::trajectories(
        &a.out.join("trajectories-failure"),
        &scenarios[0],
        &failed.iter().collect::<Vec<_>>(),
    )?;
    let mut figures = vec!["trajectories", "trajectories-failure"];
    if let Some(panel) = coverage_panel(&base, fail_index, &failed) {
        eval_plot::coverage(&a.out.join("failure-coverage"), &panel)?;
        figures.push("failure-coverage");
    }
    let curves: Vec<eval_plot::Curve> = [("LAEI", &laei_dir), ("PPO", &ppo_dir)]
        .iter()
        .filter_map(|(n, d)| eval_plot::read_curve(n, &d.join("reward_curve.csv")).ok())
        .collect();
    if !curves.is_empty() {
        eval_plot::reward_curves(&a.out.join("reward-curves"), &curves)?;
        figures.push("reward-curves");
    }
    println!(
        "wrote {}: results.csv, table2.md, summary.json, {} (.png and .svg)",
        a.out.display(),
        figures.join(", ")
    );
    Ok(())
}

/// The LAEI failure run's recovery, as the before/after panel.
fn coverage_panel(base: &Fleet, fail_index: usize, failed: &[Episode]) -> Option<CoveragePanel> {
    let laei = failed.iter().find(|e| e.method == "LAEI")?;
    let goals: Vec<[f64; 2]> = base.uavs.iter().map(|u| u.goal).collect();
    let ev = laei
        .supervisor_events
        .iter()
        .rev()
        .map(|(_, e)| e)
        .find(|e| matches!(e, SupervisorEvent::Recovery { .. }))?;
    let SupervisorEvent::Recovery {
        coverage_before,
        coverage_after,
        goals: after,
        ..
    } = ev
    else {
        return None;
    };
    Some(CoveragePanel {
        bounds: base.mission.bounds,
        r: base.mothership.coverage_r,
        failed_goal: goals.get(fail_index).copied(),
        before: goals
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != fail_index)
            .map(|(_, g)| *g)
            .collect(),
        after: after.values().map(|g| g.pos).collect(),
        coverage_before: *coverage_before,
        coverage_after: *coverage_after,
    })
}

fn verdicts(rows: &[Row]) -> Vec<String> {
    let Some(l) = rows.iter().find(|r| r.method == "LAEI") else {
        return Vec::new();
    };
    let others: Vec<&Row> = rows.iter().filter(|r| r.method != "LAEI").collect();
    let best = |f: &dyn Fn(&Row) -> f64, lower: bool| -> Option<&Row> {
        others.iter().copied().min_by(|a, b| {
            let (x, y) = (f(a), f(b));
            if lower {
                x.total_cmp(&y)
            } else {
                y.total_cmp(&x)
            }
        })
    };
    let mut v = Vec::new();
    v.push(format!(
        "- collisions: LAEI {} in {} runs ({})",
        l.collisions.mean * l.runs as f64,
        l.runs,
        if l.collisions.mean == 0.0 {
            "met: 0"
        } else {
            "NOT met: the goal is 0"
        }
    ));
    if let Some(b) = best(&|r| r.steps.mean, true) {
        v.push(format!(
            "- completion: LAEI {:.1} steps, best other {} {:.1} ({})",
            l.steps.mean,
            b.method,
            b.steps.mean,
            if l.steps.mean < b.steps.mean {
                "met: LAEI is the fastest"
            } else {
                "NOT met: LAEI is not the fastest"
            }
        ));
    }
    if let Some(b) = best(&|r| r.efficiency.mean, false) {
        v.push(format!(
            "- efficiency: LAEI {:.4}, best other {} {:.4} ({})",
            l.efficiency.mean,
            b.method,
            b.efficiency.mean,
            if l.efficiency.mean > b.efficiency.mean {
                "met: LAEI is the most efficient"
            } else {
                "NOT met: LAEI is not the most efficient"
            }
        ));
    }
    v
}

fn report_markdown(
    a: &EvalArgs,
    canonical: &[Row],
    seeds: &[Row],
    failure: &[Row],
    wall: f64,
    threads: usize,
) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "## Table 2, canonical scenario ({})\n\n{}\n",
        a.fleet.display(),
        table2::markdown(canonical)
    ));
    s.push_str(&verdicts(canonical).join("\n"));
    s.push_str(&format!(
        "\n\n## Table 2 over seeds 1..={} (mean ± 95 % interval)\n\n{}\n",
        a.seeds,
        table2::markdown(seeds)
    ));
    s.push_str(&verdicts(seeds).join("\n"));
    s.push_str(&format!(
        "\n\n## Canonical scenario, UAV {} lost at step {}\n\n{}\n",
        a.fail_uav,
        a.fail_step,
        table2::markdown(failure)
    ));
    s.push_str(&format!(
        "\nOne step is 0.1 s; a run that does not complete counts {} steps. Coverage: the union of \
         sensing discs of radius {} swept until completion. {} runs in {:.1} s on {} thread(s).\n",
        a.max_steps,
        a.sensing_r,
        canonical.iter().map(|r| r.runs).sum::<usize>()
            + seeds.iter().map(|r| r.runs).sum::<usize>()
            + failure.iter().map(|r| r.runs).sum::<usize>(),
        wall,
        threads
    ));
    s
}

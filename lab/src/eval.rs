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
use laei_sim::methods::remote::{RemoteStats, median_p99};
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
    /// Run LAEI's inference on the `laei policy-serve` at this address (the edge device in the
    /// loop): its actions are flown, local inference checks each, round trips are timed.
    #[arg(long)]
    pub remote_policy: Option<String>,
    /// The transfer check: also fly the canonical scenario with the real processes (`laei
    /// demo`: mock PX4, a bridge per UAV, primary and backup motherships), once whole and once
    /// losing `--fail-uav` at `--transfer-kill-at`, and report them beside the in-process rows.
    #[arg(long)]
    pub transfer: bool,
    /// Seconds into the demo at which the transfer check's degraded run loses the UAV.
    #[arg(long, default_value_t = 10.0)]
    pub transfer_kill_at: f64,
    /// Where the results and figures go.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

fn make(
    name: &str,
    laei: &Model,
    ppo: &Model,
    sensing_r: f64,
    remote: Option<std::net::SocketAddr>,
) -> Result<Box<dyn Method + Send>> {
    Ok(match name {
        "LAEI" if remote.is_some() => {
            Box::new(Learned::laei(laei.clone()).with_remote(remote.context("remote address")?))
        }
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

/// The models and the checked arguments an evaluation flies with.
struct Setup {
    base: Fleet,
    laei_dir: PathBuf,
    ppo_dir: PathBuf,
    laei: Model,
    ppo: Model,
    methods: Vec<String>,
    /// The failure case's UAV, as its index in the fleet.
    fail_index: usize,
    remote: Option<std::net::SocketAddr>,
}

impl Setup {
    /// Loads the fleet and both models, and checks the arguments (every method named is known,
    /// the failure's UAV is in the fleet, the edge device's address resolves).
    fn load(a: &EvalArgs) -> Result<Self> {
        let base = Fleet::load(&a.fleet)?;
        let laei_dir = base.model_dir(&a.fleet, a.model.as_deref());
        let ppo_dir = a.ppo_model.clone().unwrap_or_else(|| {
            laei_dir
                .parent()
                .map_or_else(|| PathBuf::from("ppo"), |p| p.join("ppo"))
        });
        let laei = laei_policy::Policy::load_for_flight(&laei_dir)?.model();
        let ppo = laei_policy::Policy::load_for_flight(&ppo_dir)?.model();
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
            make(m, &laei, &ppo, a.sensing_r, None)?;
        }
        let fail_index = base
            .uavs
            .iter()
            .position(|u| u.id == a.fail_uav)
            .with_context(|| format!("--fail-uav {}: the fleet has no such UAV", a.fail_uav))?;
        let remote: Option<std::net::SocketAddr> = match &a.remote_policy {
            Some(s) => Some(
                std::net::ToSocketAddrs::to_socket_addrs(s)
                    .with_context(|| format!("--remote-policy {s}: not an address"))?
                    .next()
                    .with_context(|| format!("--remote-policy {s}: resolves to nothing"))?,
            ),
            None => None,
        };
        Ok(Self {
            base,
            laei_dir,
            ppo_dir,
            laei,
            ppo,
            methods,
            fail_index,
            remote,
        })
    }
}

/// The canonical scenario first, then the random ones of seeds 1..=`seeds`.
fn scenarios(base: &Fleet, seeds: u64, physics: laei_policy::metadata::Physics) -> Vec<Scenario> {
    std::iter::once(Scenario::new(base.clone(), None, physics))
        .chain((1..=seeds).map(|s| {
            Scenario::new(
                laei_sim::random_fleet::random_fleet(base, s),
                Some(s),
                physics,
            )
        }))
        .collect()
}

/// Every method on every scenario, then every method on the canonical one with the failure.
fn jobs(scenarios: usize, methods: &[String]) -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    for k in 0..scenarios {
        for m in methods {
            jobs.push(Job {
                scenario: k,
                method: m.clone(),
                failure: false,
            });
        }
    }
    for m in methods {
        jobs.push(Job {
            scenario: 0,
            method: m.clone(),
            failure: true,
        });
    }
    jobs
}

/// The episodes flown, by kind, and their tables.
struct Evaluated {
    /// The runs without the failure, in job order.
    runs: Vec<Episode>,
    failed_runs: Vec<Episode>,
    canonical: Vec<Episode>,
    seeded: Vec<Episode>,
    rows_canonical: Vec<Row>,
    rows_seeds: Vec<Row>,
    rows_failure: Vec<Row>,
    /// LAEI against each method on the same seeds.
    paired: Vec<table2::Paired>,
    /// Every round trip to the edge device, if LAEI's inference went to one.
    edge: Option<RemoteStats>,
    wall: f64,
    threads: usize,
}

impl Evaluated {
    /// Sorts the episodes (in job order) into the runs with and without the failure, and
    /// tabulates them.
    fn of(
        all: Vec<(usize, Episode)>,
        jobs: &[Job],
        remote: bool,
        wall: f64,
        threads: usize,
    ) -> Self {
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
        // LAEI against each method on the same seeds: the paired interval is what "wins" means.
        let paired = table2::paired(&seeded, "LAEI");
        let edge = remote.then(|| {
            let mut total = RemoteStats::default();
            for e in runs.iter().chain(&failed_runs) {
                if let Some(r) = &e.remote {
                    total.merge(r);
                }
            }
            total
        });
        Self {
            runs,
            failed_runs,
            canonical,
            seeded,
            rows_canonical,
            rows_seeds,
            rows_failure,
            paired,
            edge,
            wall,
            threads,
        }
    }
}

/// Runs the evaluation: every job flown, the report printed, the results and figures written.
pub fn run(a: EvalArgs) -> Result<()> {
    let setup = Setup::load(&a)?;
    let physics = setup.laei.metadata().physics;
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    let scenarios = scenarios(&setup.base, a.seeds, physics);
    let jobs = jobs(scenarios.len(), &setup.methods);
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let started = std::time::Instant::now();
    let policies = Policies {
        laei: &setup.laei,
        ppo: &setup.ppo,
        remote: setup.remote,
    };
    let all = fly_jobs(&a, &scenarios, &jobs, &policies, setup.fail_index, threads)?;
    let wall = started.elapsed().as_secs_f64();
    let ev = Evaluated::of(all, &jobs, setup.remote.is_some(), wall, threads);
    let mut report = report_markdown(
        &a,
        &ev.rows_canonical,
        &ev.rows_seeds,
        &ev.rows_failure,
        wall,
        threads,
    );
    if !ev.paired.is_empty() {
        report.push_str(&format!(
            "\n## LAEI − each method on the same seeds (paired mean ± 95 % interval)\n\n{}",
            table2::paired_markdown(&ev.paired)
        ));
    }
    if let Some(t) = &ev.edge {
        report.push_str(&edge_markdown(t));
    }
    let transfer = if a.transfer {
        let t = transfer_check(&a, &setup.base, &ev.canonical, &ev.failed_runs, physics.dt)?;
        report.push_str(&t.0);
        t.1
    } else {
        Vec::new()
    };
    println!("{report}");
    write_results(&a, &setup, &ev, &report, &transfer)?;
    let figures = draw_figures(&a, &setup, &scenarios[0], &ev)?;
    println!(
        "wrote {}: results.csv, table2.md, summary.json, {} (.png and .svg)",
        a.out.display(),
        figures.join(", ")
    );
    Ok(())
}

/// `results.csv` (every episode), `table2.md` (the report) and `summary.json` (the tables, the
/// runs without their tracks, the edge device's figures).
fn write_results(
    a: &EvalArgs,
    setup: &Setup,
    ev: &Evaluated,
    report: &str,
    transfer: &[Episode],
) -> Result<()> {
    let write = |name: &str, data: &[u8]| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, data).with_context(|| format!("write {}", p.display()))
    };
    let mut every: Vec<Episode> = ev.runs.clone();
    every.extend(ev.failed_runs.iter().cloned());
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
            "laei_model": setup.laei_dir.display().to_string(),
            "ppo_model": setup.ppo_dir.display().to_string(),
            "seeds": a.seeds,
            "max_steps": a.max_steps,
            "sensing_r": a.sensing_r,
            "failure": { "uav": a.fail_uav, "step": a.fail_step },
            "wall_s": ev.wall,
            "edge": ev.edge.as_ref().map(|t| {
                let (m, p) = median_p99(&t.round_trip_us);
                let (im, ip) = median_p99(&t.infer_us);
                serde_json::json!({
                    "server": t.server, "round_trips": t.round_trip_us.len(), "retries": t.retries,
                    "rtt_median_us": m, "rtt_p99_us": p, "infer_median_us": im, "infer_p99_us": ip,
                    "max_abs_diff": t.max_abs_diff, "mismatches": t.mismatches,
                })
            }),
            "threads": ev.threads,
            "canonical": ev.rows_canonical,
            "seeds_table": ev.rows_seeds,
            "failure_table": ev.rows_failure,
            "paired_seeds": ev.paired,
            "canonical_runs": strip(&ev.canonical),
            "failure_runs": ev.failed_runs,
            "seed_runs": strip(&ev.seeded),
            "transfer_runs": strip(transfer),
        }))?,
    )
}

/// The trajectories of each method on the canonical scenario (whole and with the failure), the
/// failure's coverage panel and the training reward curves; returns the figures drawn.
fn draw_figures(
    a: &EvalArgs,
    setup: &Setup,
    canonical: &Scenario,
    ev: &Evaluated,
) -> Result<Vec<&'static str>> {
    let by_method = |es: &[Episode]| -> Vec<Episode> {
        setup
            .methods
            .iter()
            .filter_map(|m| es.iter().find(|e| &e.method == m).cloned())
            .collect()
    };
    let canon = by_method(&ev.canonical);
    eval_plot::trajectories(
        &a.out.join("trajectories"),
        canonical,
        &canon.iter().collect::<Vec<_>>(),
    )?;
    let failed = by_method(&ev.failed_runs);
    eval_plot::trajectories(
        &a.out.join("trajectories-failure"),
        canonical,
        &failed.iter().collect::<Vec<_>>(),
    )?;
    let mut figures = vec!["trajectories", "trajectories-failure"];
    if let Some(panel) = coverage_panel(&setup.base, setup.fail_index, &failed) {
        eval_plot::coverage(&a.out.join("failure-coverage"), &panel)?;
        figures.push("failure-coverage");
    }
    let curves: Vec<eval_plot::Curve> = [("LAEI", &setup.laei_dir), ("PPO", &setup.ppo_dir)]
        .iter()
        .filter_map(|(n, d)| eval_plot::read_curve(n, &d.join("reward_curve.csv")).ok())
        .collect();
    if !curves.is_empty() {
        eval_plot::reward_curves(&a.out.join("reward-curves"), &curves)?;
        figures.push("reward-curves");
    }
    Ok(figures)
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
    // The goal region, with room for the sensing discs, square.
    let r = base.mothership.coverage_r;
    let all: Vec<[f64; 2]> = goals
        .iter()
        .chain(after.values().map(|g| &g.pos))
        .copied()
        .collect();
    let lo = |k: usize| all.iter().map(|g| g[k]).fold(f64::INFINITY, f64::min) - 1.5 * r;
    let hi = |k: usize| all.iter().map(|g| g[k]).fold(f64::NEG_INFINITY, f64::max) + 1.5 * r;
    let (cx, cy) = ((lo(0) + hi(0)) / 2.0, (lo(1) + hi(1)) / 2.0);
    let half = ((hi(0) - lo(0)).max(hi(1) - lo(1))) / 2.0;
    Some(CoveragePanel {
        bounds: [cx - half, cy - half, cx + half, cy + half],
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

/// Flies the canonical scenario through `laei demo` (whole, then losing a UAV) and measures both
/// as the in-process runs are measured; returns the report section and the episodes.
fn transfer_check(
    a: &EvalArgs,
    base: &Fleet,
    canonical: &[Episode],
    failed: &[Episode],
    dt: f64,
) -> Result<(String, Vec<Episode>)> {
    let exe = std::env::current_exe().context("find the laei executable")?;
    let mut out = Vec::new();
    let kill_at = format!("{}", a.transfer_kill_at);
    let fail_uav = a.fail_uav.to_string();
    let cases: [(&str, &str, Vec<&str>); 2] = [
        ("transfer", "LAEI via mock PX4", vec![]),
        (
            "transfer-degraded",
            "LAEI via mock PX4, UAV lost",
            vec!["--kill-uav", &fail_uav, "--at", &kill_at],
        ),
    ];
    for (dir, name, extra) in cases {
        let d = a.out.join(dir);
        eprintln!(
            "transfer check: laei demo {} → {}",
            extra.join(" "),
            d.display()
        );
        let status = std::process::Command::new(&exe)
            .arg("demo")
            .arg("--fleet")
            .arg(&a.fleet)
            .arg("--out")
            .arg(&d)
            .args(&extra)
            .stdout(std::process::Stdio::null())
            .status()
            .context("start laei demo")?;
        let world = d.join("world.json");
        let text = std::fs::read_to_string(&world)
            .with_context(|| format!("laei demo ({status}) left no {}", world.display()))?;
        let report: laei_mock_px4::WorldReport = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a world report", world.display()))?;
        let summary: serde_json::Value = std::fs::read_to_string(d.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        let goals: Vec<laei_transforms::VmasPos> = summary["final_goals"]
            .as_array()
            .map(|gs| {
                gs.iter()
                    .filter_map(|g| {
                        Some(laei_transforms::VmasPos::new(
                            g[0].as_f64()?,
                            g[1].as_f64()?,
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let mut ep = laei_sim::transfer::episode_from_report(
            name,
            "canonical",
            base,
            &report,
            &goals,
            a.sensing_r,
            dt,
        );
        if !status.success() {
            ep.notes.push(format!("laei demo exited with {status}"));
        }
        out.push(ep);
    }
    let in_process: Vec<Episode> = canonical
        .iter()
        .filter(|e| e.method == "LAEI")
        .cloned()
        .map(|mut e| {
            e.method = "LAEI in process".into();
            e
        })
        .chain(
            failed
                .iter()
                .filter(|e| e.method == "LAEI")
                .cloned()
                .map(|mut e| {
                    e.method = "LAEI in process, UAV lost".into();
                    e
                }),
        )
        .collect();
    let mut side: Vec<Episode> = Vec::new();
    for (k, e) in in_process.into_iter().enumerate() {
        side.push(e);
        if let Some(t) = out.get(k) {
            side.push(t.clone());
        }
    }
    let md = format!(
        "\n## Transfer check: the canonical scenario through mock PX4 with the real processes\n\n\
         In process: the 2-D training physics. Via mock PX4: `laei demo` (multicopter dynamics, \
         MAVLink, bridges, primary and backup motherships over UDP), the UAV lost at {} s of the \
         demo; steps = seconds from the moment the first UAV leaves its take-off point / 0.1 s (take-off and climb excluded).\n\n{}",
        a.transfer_kill_at,
        table2::markdown(&table2::rows(&side))
    );
    Ok((md, out))
}

fn edge_markdown(t: &RemoteStats) -> String {
    let (m, p) = median_p99(&t.round_trip_us);
    let (im, ip) = median_p99(&t.infer_us);
    format!(
        "\n## Edge device in the loop (LAEI's policy at {})\n\n\
         | round trips | retries | round trip median (ms) | p99 (ms) | server inference median (ms) | p99 (ms) | max abs action diff vs local | mismatches (> {:e}) |\n\
         | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n\
         | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2e} | {} |\n",
        t.server,
        laei_sim::methods::remote::TOLERANCE,
        t.round_trip_us.len(),
        t.retries,
        m / 1e3,
        p / 1e3,
        im / 1e3,
        ip / 1e3,
        t.max_abs_diff,
        t.mismatches
    )
}

/// The models every job flies with, and the edge device if LAEI's inference goes to one.
struct Policies<'a> {
    laei: &'a Model,
    ppo: &'a Model,
    remote: Option<std::net::SocketAddr>,
}

/// Flies every job on `threads` worker threads (a progress bar on the terminal); the episodes in
/// job order, or the first error.
fn fly_jobs(
    a: &EvalArgs,
    scenarios: &[Scenario],
    jobs: &[Job],
    p: &Policies<'_>,
    fail_index: usize,
    threads: usize,
) -> Result<Vec<(usize, Episode)>> {
    let pb = ProgressBar::new(jobs.len() as u64);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} ({elapsed}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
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
                    let outcome = make(&job.method, p.laei, p.ppo, a.sensing_r, p.remote).and_then(
                        |mut m| {
                            episode::run(scn, m.as_mut(), &opts)
                                .with_context(|| format!("{} on {}", job.method, scn.name))
                        },
                    );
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
    Ok(all)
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

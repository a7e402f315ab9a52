//! `laei scale`: one mothership pair supervising N UAVs on loopback, for each N asked for.
//!
//! For each N it generates a fleet of the canonical kind (`scale_fleet`), flies the whole mission
//! with the real processes (`laei demo` as a child: the mock world, one bridge process per UAV,
//! a primary and a backup mothership, the relay), kills one UAV mid-flight, and meanwhile
//!
//! * probes the console: `GET /status` on the primary's admin API every `--probe-ms`, and the real
//!   `laei fleet status` every `--cli-every` seconds (wall time of the whole command);
//! * samples /proc every 0.5 s for the CPU time and peak RSS of every process the demo started.
//!
//! Afterwards it reads the demo's `summary.json` (ground truth from the mock: goals reached,
//! collisions, separation) and the primary's summary (its round timings, the failure and the
//! recovery), and writes `OUT/summary.json`, `OUT/summary.md` and the figures.

use crate::scale_report::{Latency, Row};
use anyhow::{Context, Result, bail};
use laei_config::ControllerKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::process::Command;

#[derive(clap::Args, Debug)]
pub struct ScaleArgs {
    /// The fleet sizes to fly, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "5,20,50")]
    pub uavs: Vec<usize>,
    /// The base fleet: its tuning, links, transform and model (its layout is replaced).
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// Where each run (OUT/n-N/) and the summary, table and figures go.
    #[arg(long, default_value = "out/scale")]
    pub out: PathBuf,
    /// Seeds the layouts (goal order, obstacles).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fly without killing a UAV mid-flight.
    #[arg(long)]
    pub no_kill: bool,
    /// Which controller the bridges fly (default: the fleet file's).
    #[arg(long, value_name = "policy|fallback")]
    pub controller: Option<ControllerKind>,
    /// The model directory, overriding the fleet file's.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Milliseconds between console probes (`GET /status`).
    #[arg(long, default_value_t = 250)]
    pub probe_ms: u64,
    /// Seconds between runs of the real `laei fleet status` (0: never).
    #[arg(long, default_value_t = 5.0)]
    pub cli_every: f64,
    /// A quick check (CI): no kill, no `laei fleet status` runs, no figures.
    #[arg(long)]
    pub quick: bool,
    /// Fly nothing: redraw the table and the figures from OUT/summary.json.
    #[arg(long)]
    pub replot: bool,
}

#[derive(Debug, Serialize, Deserialize)]
struct Summary {
    command: String,
    cores: usize,
    rows: Vec<Row>,
}

pub async fn run(a: ScaleArgs) -> Result<()> {
    if a.replot {
        let json = a.out.join("summary.json");
        let s: Summary = serde_json::from_value(read_json(&json)?)
            .with_context(|| format!("{}: not a laei scale summary", json.display()))?;
        let md = crate::scale_plot::markdown(&s.rows, &s.command);
        println!("{md}");
        std::fs::write(a.out.join("summary.md"), &md).context("write summary.md")?;
        return crate::scale_plot::figures(&a.out, &s.rows);
    }
    let base = laei_config::Fleet::load(&a.fleet)?;
    let model =
        std::path::absolute(base.model_dir(&a.fleet, a.model.as_deref())).context("model path")?;
    let controller = a.controller.unwrap_or(base.policy.controller);
    if a.uavs.is_empty() {
        bail!("--uavs: name at least one fleet size");
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    let mut rows = Vec::new();
    for &n in &a.uavs {
        let mut fleet = crate::scale_fleet::scale_fleet(&base, n, a.seed)
            .with_context(|| format!("a fleet of {n}"))?;
        fleet.policy.model = model.display().to_string();
        let dir = a.out.join(format!("n-{n}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("create {}", dir.display()))?;
        let path = dir.join("fleet.toml");
        std::fs::write(&path, fleet.to_toml())
            .with_context(|| format!("write {}", path.display()))?;
        eprintln!(
            "== {n} UAVs, {} obstacles, arena {:.2} units: flying (logs in {})",
            fleet.obstacles.len(),
            crate::scale_fleet::side_for(n),
            dir.display()
        );
        let row = fly(&a, &fleet, &path, &dir, &model, controller).await?;
        print_row(&row);
        rows.push(row);
    }
    let summary = Summary {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
        rows,
    };
    let json = a.out.join("summary.json");
    std::fs::write(&json, serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("write {}", json.display()))?;
    let md = crate::scale_plot::markdown(&summary.rows, &summary.command);
    println!("{md}");
    std::fs::write(a.out.join("summary.md"), &md).context("write summary.md")?;
    if !a.quick {
        crate::scale_plot::figures(&a.out, &summary.rows)?;
    }
    println!(
        "wrote {} (summary.json, summary.md{}, n-N/)",
        a.out.display(),
        if a.quick { "" } else { ", scale-*.png/.svg" }
    );
    let failed: Vec<usize> = summary
        .rows
        .iter()
        .filter(|r| !r.ok)
        .map(|r| r.uavs)
        .collect();
    if !failed.is_empty() {
        bail!("the mission failed at N = {failed:?}: see the table and the n-N/ logs");
    }
    Ok(())
}

/// The sampled state of one process the demo started.
#[derive(Debug, Clone)]
struct Tracked {
    kind: String,
    start_unix: f64,
    cpu_s: f64,
    last_unix: f64,
    hwm_kb: u64,
}

/// One run of N UAVs: the arena's side, the UAV killed mid-flight (id, seconds in) and the demo's
/// timeout.
struct Plan {
    side: f64,
    kill: Option<(u32, f64)>,
    timeout: f64,
}

impl Plan {
    /// The kill about a third of the way across, after start-up (none with `--no-kill`,
    /// `--quick` or a single UAV), and a timeout that grows with the crossing and with N.
    fn for_fleet(a: &ScaleArgs, fleet: &laei_config::Fleet) -> Self {
        let n = fleet.uavs.len();
        let side = crate::scale_fleet::side_for(n);
        let crossing_s = 0.8 * side / fleet.guidance.v_max;
        let startup_s = 3.0 + 0.15 * n as f64;
        let kill = (!a.no_kill && !a.quick && n >= 2)
            .then(|| (n.div_ceil(2) as u32, startup_s + 5.0 + 0.35 * crossing_s));
        let timeout = 60.0 + 2.0 * crossing_s + n as f64;
        Self {
            side,
            kill,
            timeout,
        }
    }
}

/// What watching one demo gathered: its processes' usage and the console's latencies.
#[derive(Debug, Default)]
struct Watched {
    procs: BTreeMap<u32, Tracked>,
    peak_total_kb: u64,
    api: Vec<f64>,
    api_failures: usize,
    cli: Vec<f64>,
    cli_failures: usize,
}

/// Flies one fleet through `laei demo` (a child), watching it, and measures the run as a [`Row`].
async fn fly(
    a: &ScaleArgs,
    fleet: &laei_config::Fleet,
    fleet_path: &Path,
    dir: &Path,
    model: &Path,
    controller: laei_config::ControllerKind,
) -> Result<Row> {
    let n = fleet.uavs.len();
    let plan = Plan::for_fleet(a, fleet);
    let exe = std::env::current_exe().context("own executable")?;
    let stdout = std::fs::File::create(dir.join("demo.txt")).context("create demo.txt")?;
    let mut cmd = Command::new(&exe);
    cmd.arg("demo")
        .arg("--fleet")
        .arg(fleet_path)
        .arg("--out")
        .arg(dir)
        .arg("--model")
        .arg(model)
        .args(["--controller", &controller.to_string()])
        .args(["--timeout", &format!("{:.0}", plan.timeout)])
        .stdout(Stdio::from(stdout))
        .stderr(Stdio::piped());
    if let Some((id, at)) = plan.kill {
        cmd.args(["--kill-uav", &id.to_string(), "--at", &format!("{at:.1}")]);
    }
    let load_avg_1m_before = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok());
    let started = Instant::now();
    let (mut child, demo_pid) = start_demo(&mut cmd, dir)?;
    let (status, w) = watch_demo(a, &exe, &mut child, demo_pid, dir).await?;
    let wall_s = started.elapsed().as_secs_f64();
    let demo = read_json(&dir.join("summary.json")).with_context(|| {
        format!(
            "the demo wrote no summary (exit {status}; see {})",
            dir.display()
        )
    })?;
    let mut row = Row {
        uavs: n,
        obstacles: fleet.obstacles.len(),
        arena_side: plan.side,
        controller: controller.to_string(),
        ok: status.success() && demo["ok"].as_bool().unwrap_or(false),
        wall_s,
        collisions: demo["collisions"].as_u64().unwrap_or(0),
        min_separation_m: demo["min_separation_m"].as_f64(),
        console_api: Latency::of(&w.api, w.api_failures),
        console_cli: Latency::of(&w.cli, w.cli_failures),
        peak_total_rss_mb: w.peak_total_kb as f64 / 1024.0,
        load_avg_1m_before,
        relay_kernel_drops: demo["relay"]["kernel_drops"].as_u64(),
        ..Default::default()
    };
    record_survivors(&mut row, &demo);
    let primary = &demo["supervision"]["primary"];
    row.supervisor = primary["timing"].clone();
    if let Some(kill) = plan.kill {
        record_kill(&mut row, kill, primary, &w.procs);
    }
    record_usage(&mut row, &w.procs);
    Ok(row)
}

/// Spawns the demo, tied to this process, its stderr copied to `DIR/demo.log`; the child and
/// its pid.
fn start_demo(cmd: &mut Command, dir: &Path) -> Result<(tokio::process::Child, u32)> {
    let mut child = crate::launch::spawn_tied(cmd).context("spawn laei demo")?;
    let demo_pid = child.id().context("the demo has no pid")?;
    let stderr = child.stderr.take().context("demo stderr is not piped")?;
    let log_path = dir.join("demo.log");
    tokio::spawn(async move {
        let mut log = tokio::fs::File::create(&log_path).await.ok();
        let mut lines = BufReader::new(stderr).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            if let Some(f) = log.as_mut() {
                let _ = f.write_all(format!("{line}\n").as_bytes()).await;
            }
        }
    });
    Ok((child, demo_pid))
}

/// Until the demo exits: samples /proc every 0.5 s and, once its readiness file names the
/// primary's admin API, probes the console every `--probe-ms` (and `laei fleet status` every
/// `--cli-every` s). Returns the demo's exit status and what was gathered.
async fn watch_demo(
    a: &ScaleArgs,
    exe: &Path,
    child: &mut tokio::process::Child,
    demo_pid: u32,
    dir: &Path,
) -> Result<(std::process::ExitStatus, Watched)> {
    // The primary's admin API, from the demo's readiness file once it is written.
    let ready_path = dir.join(crate::demo::READY_FILE);
    let mut console: Option<(String, laei_fleet::Client)> = None;

    let btime = boot_time().unwrap_or(0.0);
    let mut w = Watched::default();
    let mut probe = tokio::time::interval(Duration::from_millis(a.probe_ms.max(10)));
    probe.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_sample = Instant::now() - Duration::from_secs(1);
    let mut last_cli = Instant::now();
    let cli_every = if a.quick { 0.0 } else { a.cli_every };
    let status = loop {
        tokio::select! {
            st = child.wait() => break st.context("wait for the demo")?,
            _ = probe.tick() => {}
        }
        if last_sample.elapsed() >= Duration::from_millis(500) {
            last_sample = Instant::now();
            w.peak_total_kb = w.peak_total_kb.max(sample(demo_pid, btime, &mut w.procs));
        }
        if console.is_none() {
            console = read_json(&ready_path)
                .ok()
                .and_then(|r| r["admins"][0].as_str().map(String::from))
                .map(|admin| (admin.clone(), laei_fleet::Client::new(admin, None)));
        }
        let Some((admin, client)) = &console else {
            continue;
        };
        // One `GET /status` as `laei fleet status` makes it (connect, ask, read and parse the
        // whole answer): its wall time is the console's latency.
        let t = Instant::now();
        match client.status().await {
            Ok(_) => w.api.push(t.elapsed().as_secs_f64() * 1e3),
            Err(e) => {
                w.api_failures += 1;
                tracing::debug!("console probe: {e:#}");
            }
        }
        if cli_every > 0.0 && last_cli.elapsed().as_secs_f64() >= cli_every {
            last_cli = Instant::now();
            let t = Instant::now();
            let out = Command::new(exe)
                .args(["fleet", "status", "--admin", admin])
                .stdin(Stdio::null())
                .output()
                .await;
            match out {
                Ok(o) if o.status.success() => w.cli.push(t.elapsed().as_secs_f64() * 1e3),
                _ => w.cli_failures += 1,
            }
        }
    };
    Ok((status, w))
}

/// The demo's survivors (UAVs not killed), how many reached their goals, and when the last did
/// (only if all of them did).
fn record_survivors(row: &mut Row, demo: &serde_json::Value) {
    let uavs = demo["uavs"].as_array().cloned().unwrap_or_default();
    let survivors: Vec<&serde_json::Value> = uavs
        .iter()
        .filter(|u| !u["killed"].as_bool().unwrap_or(false))
        .collect();
    row.survivors = survivors.len();
    row.reached = survivors
        .iter()
        .filter(|u| u["reached"].as_bool().unwrap_or(false))
        .count();
    row.completion_s = (row.reached == row.survivors && row.survivors > 0)
        .then(|| {
            survivors
                .iter()
                .filter_map(|u| u["time_s"].as_f64())
                .reduce(f64::max)
        })
        .flatten();
}

/// The kill and the primary's answer to it: kill → detection and kill → recovery (from the
/// mock's start, as the demo's `--at` counts), and the recovery's compute.
fn record_kill(
    row: &mut Row,
    (id, at): (u32, f64),
    primary: &serde_json::Value,
    procs: &BTreeMap<u32, Tracked>,
) {
    row.killed_uav = Some(id);
    row.kill_at_s = Some(at);
    let mock_start = procs
        .values()
        .find(|p| p.kind == "mock-px4")
        .map(|p| p.start_unix);
    let events = primary["events"].as_array().cloned().unwrap_or_default();
    let failed_at = events
        .iter()
        .find(|e| e["event"] == "uav_failed" && e["id"].as_u64() == Some(u64::from(id)))
        .and_then(|e| e["unix_s"].as_f64());
    let rec = primary["timing"]["recoveries"]
        .as_array()
        .and_then(|r| r.first())
        .cloned();
    if let Some(t0) = mock_start.map(|s| s + at) {
        row.kill_to_detect_s = failed_at.map(|t| t - t0);
        row.kill_to_recovery_s = rec
            .as_ref()
            .and_then(|r| r["unix_s"].as_f64())
            .map(|t| t - t0);
    }
    row.recovery_compute_ms = rec
        .and_then(|r| r["compute_us"].as_f64())
        .map(|us| us / 1e3);
}

/// Each kind of process's CPU (% over its life) and peak RSS, summed and the most of one.
fn record_usage(row: &mut Row, procs: &BTreeMap<u32, Tracked>) {
    for p in procs.values() {
        let u = row.usage.entry(p.kind.clone()).or_default();
        let life = (p.last_unix - p.start_unix).max(1e-3);
        let cpu = 100.0 * p.cpu_s / life;
        let mb = p.hwm_kb as f64 / 1024.0;
        u.processes += 1;
        u.cpu_pct_sum += cpu;
        u.cpu_pct_max = u.cpu_pct_max.max(cpu);
        u.peak_rss_mb_sum += mb;
        u.peak_rss_mb_max = u.peak_rss_mb_max.max(mb);
    }
}

/// One look at the demo and its children: updates `procs`, returns their RSS summed (kB).
fn sample(demo: u32, btime: f64, procs: &mut BTreeMap<u32, Tracked>) -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let mut pids = vec![demo];
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
                continue;
            };
            if stat(pid).is_some_and(|s| s.ppid == demo) {
                pids.push(pid);
            }
        }
    }
    let mut total = 0;
    for pid in pids {
        let Some(s) = stat(pid) else { continue };
        let (hwm, rss) = memory(pid);
        total += rss;
        let t = procs.entry(pid).or_insert_with(|| Tracked {
            kind: if pid == demo {
                "demo".into()
            } else {
                kind_of(pid)
            },
            start_unix: btime + s.start_ticks / 100.0,
            cpu_s: 0.0,
            last_unix: now,
            hwm_kb: 0,
        });
        t.cpu_s = s.cpu_s;
        t.last_unix = now;
        t.hwm_kb = t.hwm_kb.max(hwm);
    }
    total
}

struct Stat {
    ppid: u32,
    cpu_s: f64,
    start_ticks: f64,
}

/// `/proc/PID/stat`: parent, user + system CPU (s), start time (clock ticks since boot; 100 Hz
/// as everywhere on Linux, as `laei bench` assumes too).
fn stat(pid: u32) -> Option<Stat> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let f: Vec<&str> = text.rsplit_once(')')?.1.split_whitespace().collect();
    let num = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok());
    Some(Stat {
        ppid: f.get(1)?.parse().ok()?,
        cpu_s: (num(11)? + num(12)?) / 100.0,
        start_ticks: num(19)?,
    })
}

/// (VmHWM, VmRSS) in kB.
fn memory(pid: u32) -> (u64, u64) {
    crate::procfs::proc_sample(pid).map_or((0, 0), |p| (p.hwm_kb, p.rss_kb))
}

fn kind_of(pid: u32) -> String {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let args: Vec<String> = cmdline
        .split(|b| *b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    let has = |s: &str| args.iter().any(|a| a == s);
    if has("mock-px4") {
        "mock-px4".into()
    } else if has("bridge") {
        "bridge".into()
    } else if has("mothership") && has("primary") {
        "mothership-primary".into()
    } else if has("mothership") {
        "mothership-backup".into()
    } else {
        "other".into()
    }
}

fn boot_time() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("btime "))?
        .trim()
        .parse()
        .ok()
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    let bytes = std::fs::read(path).with_context(|| format!("read {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("parse {}", path.display()))
}

fn print_row(r: &Row) {
    let opt = |x: Option<f64>, unit: &str| x.map_or("-".into(), |v| format!("{v:.2} {unit}"));
    let us = |k: &str, q: &str| r.supervisor[k][q].as_f64().map(|v| v / 1e3);
    println!(
        "\n{} UAVs ({} obstacles, arena {:.2} units, {})",
        r.uavs, r.obstacles, r.arena_side, r.controller
    );
    println!(
        "  mission ok            {}",
        if r.ok { "yes" } else { "NO" }
    );
    println!(
        "  at goal               {}/{} survivors, last at {}",
        r.reached,
        r.survivors,
        opt(r.completion_s, "s")
    );
    println!(
        "  collisions            {}, min separation {}",
        r.collisions,
        opt(r.min_separation_m, "m")
    );
    if let Some(id) = r.killed_uav {
        println!(
            "  UAV {id} killed          detected after {}, recovery sent after {}, computed in {}",
            opt(r.kill_to_detect_s, "s"),
            opt(r.kill_to_recovery_s, "s"),
            opt(r.recovery_compute_ms, "ms")
        );
    }
    println!(
        "  supervisor round      median {} p99 {} max {} (tick compute p99 {}, period p99 {})",
        opt(us("round", "median_us"), "ms"),
        opt(us("round", "p99_us"), "ms"),
        opt(us("round", "max_us"), "ms"),
        opt(us("tick", "p99_us"), "ms"),
        opt(us("tick_period", "p99_us"), "ms"),
    );
    println!(
        "  console GET /status   median {:.2} p99 {:.2} max {:.2} ms ({} probes, {} failed); laei fleet status median {:.0} ms",
        r.console_api.median_ms,
        r.console_api.p99_ms,
        r.console_api.max_ms,
        r.console_api.count,
        r.console_api.failures,
        r.console_cli.median_ms
    );
    for (k, u) in &r.usage {
        println!(
            "  {k:<21} {} proc, CPU {:.1} % (max one {:.1} %), peak RSS {:.1} MB (max one {:.1} MB)",
            u.processes, u.cpu_pct_sum, u.cpu_pct_max, u.peak_rss_mb_sum, u.peak_rss_mb_max
        );
    }
}

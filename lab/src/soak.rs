//! `laei soak`: the whole system flying for a long time — one mock PX4 world, one bridge process
//! per UAV, the primary and backup motherships and the relay, as in `laei demo` — with repeated
//! missions: whenever every UAV holds at its goal, the operator's API sends the swarm back (the
//! goal set alternates between the fleet's goals and its starts). Every `--sample-s` it records
//! each process's CPU time and RSS from /proc; the bridges log their loop latency and drop counters
//! each minute; the mock counts what it dropped. At the end: `soak.csv`, `summary.json`,
//! `summary.md` and `soak.png`/`.svg` (RSS, CPU, loop p99, drops per minute), and the verdict on
//! memory: RSS after warm-up flat within 5 %.

use crate::soak_plot::{Panel, panels};
use anyhow::{Context, Result, bail};
use laei_config::ControllerKind;
use laei_config::Fleet;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::process::{Child, Command};

#[derive(clap::Args, Debug)]
pub struct SoakArgs {
    /// The fleet file flown over and over (its goals alternate with its starts).
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    #[arg(long, default_value = "out/soak")]
    pub out: PathBuf,
    /// How long to fly: `30m`, `90s`, `1h` or seconds.
    #[arg(long, default_value = "30m")]
    pub duration: String,
    /// Seconds between /proc samples.
    #[arg(long, default_value_t = 5.0)]
    pub sample_s: f64,
    /// RSS is judged from this many minutes in (allocators and caches settle first).
    #[arg(long, default_value_t = 5.0)]
    pub warmup_min: f64,
    /// Which controller the bridges fly (default: the fleet file's).
    #[arg(long, value_name = "policy|fallback")]
    pub controller: Option<ControllerKind>,
}

/// `30m`, `90s`, `1h`, `45` (seconds).
pub fn parse_duration(s: &str) -> Result<Duration> {
    let s = s.trim();
    let (num, unit) = match s.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&s[..i], &s[i..]),
        None => (s, "s"),
    };
    let v: f64 = num
        .trim()
        .parse()
        .with_context(|| format!("--duration {s:?}: expected e.g. 30m, 90s, 1h"))?;
    let k = match unit {
        "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        _ => bail!("--duration {s:?}: unit must be s, m or h"),
    };
    if !(v.is_finite() && v > 0.0) {
        bail!("--duration {s:?}: must be > 0");
    }
    Ok(Duration::from_secs_f64(v * k))
}

/// One process's CPU time (utime + stime, s) and resident set (KiB), from /proc.
fn proc_sample(pid: u32) -> Option<(f64, u64)> {
    crate::procfs::proc_sample(pid).map(|p| (p.cpu_s, p.rss_kb))
}

#[derive(Debug, Clone, Serialize)]
struct Sample {
    t_s: f64,
    process: String,
    cpu_s: f64,
    rss_kib: u64,
}

#[derive(Debug, Clone, Serialize)]
struct ProcessVerdict {
    process: String,
    /// `None` when the run ended before the warm-up did (nothing to judge).
    rss_after_warmup_mib: Option<f64>,
    rss_last_mib: f64,
    growth_pct: Option<f64>,
    cpu_pct_mean: f64,
    flat: bool,
}

#[derive(Debug, Serialize)]
struct SoakSummary {
    duration_s: f64,
    missions_completed: u64,
    mission_times_s: Vec<f64>,
    collisions: u64,
    detections: u64,
    processes: Vec<ProcessVerdict>,
    /// `None`: not judged, the run was shorter than the warm-up plus two minutes.
    rss_flat_within_5_pct: Option<bool>,
    /// Per minute, the worst bridge's loop-latency p99 (ms).
    loop_p99_ms_per_min: Vec<f64>,
    loop_p99_ms_max: f64,
    /// Per minute, messages dropped: damaged frames the bridges refused plus datagrams the mock
    /// dropped (none are expected without injected faults).
    dropped_per_min: Vec<u64>,
    /// Per minute, setpoints the bridges sent (all UAVs).
    setpoints_per_min: Vec<u64>,
    ok: bool,
}

/// A bridge's `--stats` lines (one per minute): (p99 µs, dropped, setpoints).
fn loop_stats(stats: &Path) -> Vec<(u64, u64, u64)> {
    let Ok(text) = std::fs::read_to_string(stats) else {
        return Vec::new();
    };
    text.lines()
        .filter_map(|l| serde_json::from_str::<laei_bridge::daemon::LoopStats>(l).ok())
        .map(|s| (s.p99_us, s.px4_bad_frames + s.swarm_rejected, s.setpoints))
        .collect()
}

async fn sigint(child: &mut Child) {
    if let Some(pid) = child.id() {
        let _ = Command::new("kill")
            .args(["-INT", &pid.to_string()])
            .status()
            .await;
    }
    if tokio::time::timeout(Duration::from_secs(5), child.wait())
        .await
        .is_err()
    {
        let _ = child.start_kill();
        let _ = child.wait().await;
    }
}

/// Runs the soak: the swarm started and launched, the missions flown until `--duration` is up,
/// every process stopped, the results written and judged.
pub async fn run(a: SoakArgs) -> Result<()> {
    let duration = check_args(&a)?;
    let (fleet, fleet_path) = soak_fleet(&a, duration)?;
    let controller = a.controller.unwrap_or(fleet.policy.controller);
    let model = std::path::absolute(fleet.model_dir(&a.fleet, None)).context("model")?;
    let exe = std::env::current_exe().context("own executable")?;
    let started = Instant::now();

    let mut swarm = Swarm::start(&a, &exe, &fleet_path, controller, &model).await?;
    laei_fleet::launch_when_go(&swarm.client, fleet.uavs.len(), Duration::from_secs(60))
        .await
        .context("the soak's launch")?;
    eprintln!(
        "soak for {:.0} min: `laei fleet status --admin {}` shows the swarm",
        duration.as_secs_f64() / 60.0,
        swarm.admin
    );
    let flown = fly_missions(&a, &fleet, &swarm, started, duration).await;
    let (collisions, detections) = swarm.stop().await;

    write_results(
        &a,
        duration,
        &swarm.bridges.iter().map(|b| b.0).collect::<Vec<_>>(),
        flown.samples,
        flown.mission_times,
        &flown.mock_dropped,
        collisions,
        detections,
    )
}

/// The soak's length from `--duration`, once `--sample-s` is checked (a run too short to judge
/// RSS is only noted).
fn check_args(a: &SoakArgs) -> Result<Duration> {
    let duration = parse_duration(&a.duration)?;
    if !(a.sample_s.is_finite() && a.sample_s >= 0.5) {
        bail!("--sample-s = {}: must be ≥ 0.5", a.sample_s);
    }
    if duration.as_secs_f64() < a.warmup_min * 60.0 + 120.0 {
        eprintln!(
            "note: --duration {} is shorter than --warmup-min ({}) + 2 min: RSS is recorded in \
             soak.csv but not judged",
            a.duration, a.warmup_min
        );
    }
    Ok(duration)
}

/// The fleet flown, written to `OUT/fleet.toml` (OUT created), and its path.
fn soak_fleet(a: &SoakArgs, duration: Duration) -> Result<(Fleet, PathBuf)> {
    let mut fleet = Fleet::load(&a.fleet)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    // Hold at each goal until the next mission is sent, never land on our own (neither after
    // holding nor at the mission timeout).
    fleet.mission.hold_s = duration.as_secs_f64() + 600.0;
    fleet.mission.timeout_s = duration.as_secs_f64() + 600.0;
    fleet.validate().context("soak fleet")?;
    let fleet_path = a.out.join("fleet.toml");
    std::fs::write(&fleet_path, fleet.to_toml())
        .with_context(|| format!("write {}", fleet_path.display()))?;
    Ok((fleet, fleet_path))
}

/// The processes the soak flies: the mock world, the motherships (and the client of the
/// primary's admin API) and one bridge per UAV; the relay runs in this process. Fields drop in
/// the reverse order of their start.
struct Swarm {
    bridges: Vec<(u32, Child)>,
    client: laei_fleet::Client,
    admin: String,
    sup: crate::demo_supervisors::Supervisors,
    ready: laei_mock_px4::Ready,
    mock: Child,
}

impl Swarm {
    /// Starts the mock (its battery drain slowed), the relay, the motherships and the bridges.
    async fn start(
        a: &SoakArgs,
        exe: &Path,
        fleet_path: &Path,
        controller: ControllerKind,
        model: &Path,
    ) -> Result<Self> {
        // 30 min use 36 % of the battery: the flight is not ended by its failsafe.
        let mut mock_cmd = crate::launch::mock_command(exe, fleet_path);
        mock_cmd.args(["--battery-drain-per-s", "0.0002"]);
        let (mock, ready) = crate::launch::start_mock(
            &mut mock_cmd,
            &a.out.join("mock-px4.log"),
            Duration::from_secs(20),
        )
        .await?;
        let relay = UdpSocket::bind("127.0.0.1:0").await.context("relay")?;
        let relay_addr = relay.local_addr()?;
        tokio::spawn(crate::impair_cmd::relay(
            relay,
            Default::default(),
            None,
            Default::default(),
            None,
        ));
        let sup = crate::demo_supervisors::Supervisors::start(
            exe,
            fleet_path,
            &a.out,
            &relay_addr.to_string(),
        )
        .await?;
        let admin = sup.admin().context("no admin API")?;
        let client = laei_fleet::Client::new(admin.clone(), None);
        let bridges = crate::launch::Bridges {
            fleet: fleet_path,
            relay: relay_addr,
            controller,
            model,
            out: &a.out,
            exit_after_landing: false,
            auto_launch: false,
        }
        .spawn(exe, &ready)?;
        Ok(Self {
            bridges,
            client,
            admin,
            sup,
            ready,
            mock,
        })
    }

    /// The mock's last status, then every bridge interrupted, the motherships stopped and the
    /// mock shut down. Returns (collisions, the motherships' detections).
    async fn stop(&mut self) -> (u64, u64) {
        let final_status =
            crate::demo::control(self.ready.control, &serde_json::json!({"cmd": "status"}))
                .await
                .unwrap_or_default();
        for (_, c) in self.bridges.iter_mut() {
            sigint(c).await;
        }
        let supervision = self.sup.stop(0.0).await;
        let _ =
            crate::demo::control(self.ready.control, &serde_json::json!({"cmd": "shutdown"})).await;
        let _ = tokio::time::timeout(Duration::from_secs(5), self.mock.wait()).await;
        (
            final_status["collisions"].as_u64().unwrap_or(0),
            supervision.detections,
        )
    }
}

/// What the soak recorded while flying.
#[derive(Debug, Default)]
struct Flown {
    samples: Vec<Sample>,
    mission_times: Vec<f64>,
    /// (seconds in, datagrams the mock dropped so far).
    mock_dropped: Vec<(f64, u64)>,
}

/// Flies until `duration` is up: every `--sample-s` a /proc sample of every process and the
/// mock's drop count, and the next mission whenever the last one is done.
async fn fly_missions(
    a: &SoakArgs,
    fleet: &Fleet,
    swarm: &Swarm,
    started: Instant,
    duration: Duration,
) -> Flown {
    let pb = indicatif::ProgressBar::new(duration.as_secs());
    pb.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {elapsed}/{duration} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut flown = Flown::default();
    let mut next_sample = Instant::now();
    let mut missions = Missions::new(fleet);
    while started.elapsed() < duration {
        tokio::time::sleep(Duration::from_millis(500)).await;
        let t = started.elapsed().as_secs_f64();
        pb.set_position(t as u64);
        if Instant::now() >= next_sample {
            next_sample += Duration::from_secs_f64(a.sample_s);
            sample_swarm(swarm, t, &mut flown).await;
        }
        missions
            .step(&swarm.client, &mut flown.mission_times, &pb)
            .await;
    }
    pb.finish_and_clear();
    flown
}

/// One /proc sample of every process of the run at `t` s, and the mock's drops so far.
async fn sample_swarm(swarm: &Swarm, t: f64, flown: &mut Flown) {
    let mut procs: Vec<(String, Option<u32>)> = vec![
        ("mock".into(), swarm.mock.id()),
        ("soak+relay".into(), Some(std::process::id())),
    ];
    procs.extend(
        swarm
            .bridges
            .iter()
            .map(|(id, c)| (format!("bridge-{id}"), c.id())),
    );
    procs.push((
        "mothership-primary".into(),
        swarm.sup.primary.as_ref().and_then(|c| c.id()),
    ));
    procs.push((
        "mothership-backup".into(),
        swarm.sup.backup.as_ref().and_then(|c| c.id()),
    ));
    for (name, pid) in procs {
        if let Some((cpu_s, rss_kib)) = pid.and_then(proc_sample) {
            flown.samples.push(Sample {
                t_s: t,
                process: name,
                cpu_s,
                rss_kib,
            });
        }
    }
    if let Ok(st) =
        crate::demo::control(swarm.ready.control, &serde_json::json!({"cmd": "status"})).await
    {
        let d: u64 = st["vehicles"]
            .as_array()
            .map(|vs| {
                vs.iter()
                    .map(|v| {
                        v["rx_dropped"].as_u64().unwrap_or(0) + v["lost"].as_u64().unwrap_or(0)
                    })
                    .sum()
            })
            .unwrap_or(0);
        flown.mock_dropped.push((t, d));
    }
}

/// The repeated missions: the fleet's goals and its starts in turn.
struct Missions {
    goal_sets: [Vec<[f64; 2]>; 2],
    /// The set the next mission flies to.
    next_set: usize,
    started: Instant,
    at_goal_since: Option<Instant>,
}

impl Missions {
    /// The first mission (to the fleet's goals) is flying; the next goes back to the starts.
    fn new(fleet: &Fleet) -> Self {
        Self {
            goal_sets: [
                fleet.uavs.iter().map(|u| u.goal).collect::<Vec<_>>(),
                fleet.uavs.iter().map(|u| u.start).collect::<Vec<_>>(),
            ],
            next_set: 1,
            started: Instant::now(),
            at_goal_since: None,
        }
    }

    /// Sends the next mission once every operational UAV has held its goal for 2 s (the time of
    /// the one done goes to `times`).
    async fn step(
        &mut self,
        client: &laei_fleet::Client,
        times: &mut Vec<f64>,
        pb: &indicatif::ProgressBar,
    ) {
        let Ok(status) = client.call("GET", "/status", None).await else {
            return;
        };
        let uavs = status["uavs"].as_array().cloned().unwrap_or_default();
        let all_there = !uavs.is_empty()
            && uavs
                .iter()
                .filter(|u| u["failed"] != true)
                .all(|u| u["at_goal"] == true);
        if !all_there {
            self.at_goal_since = None;
            return;
        }
        let since = *self.at_goal_since.get_or_insert_with(Instant::now);
        if since.elapsed() < Duration::from_secs(2) {
            return;
        }
        self.at_goal_since = None;
        times.push(self.started.elapsed().as_secs_f64());
        let goals: Vec<serde_json::Value> = self.goal_sets[self.next_set]
            .iter()
            .map(|g| serde_json::json!([g[0], g[1]]))
            .collect();
        match client
            .call(
                "POST",
                "/goals",
                Some(serde_json::json!({ "goals": goals })),
            )
            .await
        {
            Ok(_) => {
                self.next_set = 1 - self.next_set;
                self.started = Instant::now();
                pb.set_message(format!("{} missions", times.len()));
            }
            Err(e) => tracing::warn!("could not send the next mission: {e:#}"),
        }
    }
}

type Points = Vec<(f64, f64)>;
type Series = Vec<(String, Points)>;
/// Turns one process's samples into points.
type SeriesOf = dyn Fn(&[&Sample]) -> Points;

/// Each process's RSS growth from the minute after warm-up to the last minute, and its mean CPU
/// (a run too short to judge has no "after warm-up" figure and is never "flat").
fn rss_verdicts(
    by_proc: &BTreeMap<String, Vec<&Sample>>,
    warm: f64,
    end: f64,
    judged: bool,
) -> Vec<ProcessVerdict> {
    let mean = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let mut verdicts = Vec::new();
    for (name, ss) in by_proc {
        let window = |from: f64, to: f64| -> Vec<f64> {
            ss.iter()
                .filter(|s| s.t_s >= from && s.t_s < to)
                .map(|s| s.rss_kib as f64 / 1024.0)
                .collect()
        };
        // The minute after warm-up against the last minute (a run shorter than the warm-up
        // plus two minutes has no minute after warm-up to compare: not judged, never "met").
        let after = window(warm, warm + 60.0);
        let first = (judged && !after.is_empty()).then(|| mean(&after));
        let last = mean(&window(end - 60.0, end + 1.0));
        let growth = first.filter(|f| *f > 0.0).map(|f| (last - f) / f * 100.0);
        let (c0, c1) = (ss.first(), ss.last());
        let cpu = match (c0, c1) {
            (Some(x), Some(y)) if y.t_s > x.t_s => (y.cpu_s - x.cpu_s) / (y.t_s - x.t_s) * 100.0,
            _ => 0.0,
        };
        verdicts.push(ProcessVerdict {
            process: name.clone(),
            rss_after_warmup_mib: first,
            rss_last_mib: last,
            growth_pct: growth,
            cpu_pct_mean: cpu,
            flat: growth.is_some_and(|g| g <= 5.0),
        });
    }
    verdicts
}

/// Per minute: the worst bridge's loop p99 (ms), the messages dropped (the bridges' refused frames
/// plus the mock's drops) and the setpoints all bridges sent.
fn per_minute(
    out: &Path,
    uavs: &[u32],
    end: f64,
    mock_dropped: &[(f64, u64)],
) -> (Vec<f64>, Vec<u64>, Vec<u64>) {
    // Per-minute bridge figures: the k-th `--stats` line of each bridge is minute k + 1.
    let minutes = (end / 60.0).floor() as usize;
    let mut p99 = vec![0.0f64; minutes];
    let mut dropped = vec![0u64; minutes];
    let mut setpoints = vec![0u64; minutes];
    for id in uavs {
        for (k, (p, d, sp)) in loop_stats(&out.join(format!("bridge-{id}.stats.jsonl")))
            .into_iter()
            .enumerate()
            .take(minutes)
        {
            p99[k] = p99[k].max(p as f64 / 1000.0);
            dropped[k] += d;
            setpoints[k] += sp;
        }
    }
    let mock_at = |t: f64| {
        mock_dropped
            .iter()
            .rev()
            .find(|m| m.0 <= t)
            .map(|m| m.1)
            .unwrap_or(0)
    };
    for (k, d) in dropped.iter_mut().enumerate() {
        *d += mock_at((k + 1) as f64 * 60.0).saturating_sub(mock_at(k as f64 * 60.0));
    }
    (p99, dropped, setpoints)
}

/// `soak.png`/`.svg`: RSS and CPU per process (one bridge for all), the worst bridge's loop p99
/// and the drops, per minute.
fn draw(
    out: &Path,
    by_proc: &BTreeMap<String, Vec<&Sample>>,
    p99: &[f64],
    dropped: &[u64],
) -> Result<()> {
    let series = |f: &SeriesOf| -> Series {
        by_proc
            .iter()
            .filter(|(n, _)| !n.starts_with("bridge-") || n.as_str() == "bridge-1")
            .map(|(n, ss)| (n.clone(), f(ss)))
            .collect()
    };
    let rss = series(&|ss| {
        ss.iter()
            .map(|s| (s.t_s / 60.0, s.rss_kib as f64 / 1024.0))
            .collect()
    });
    let cpu = series(&|ss| {
        ss.windows(2)
            .map(|w| {
                let dt = (w[1].t_s - w[0].t_s).max(1e-6);
                (w[1].t_s / 60.0, (w[1].cpu_s - w[0].cpu_s) / dt * 100.0)
            })
            .collect()
    });
    let per_min = |v: &[f64]| {
        v.iter()
            .enumerate()
            .map(|(k, y)| ((k + 1) as f64, *y))
            .collect()
    };
    panels(
        &out.join("soak"),
        "minutes",
        &[
            Panel {
                title: "RSS (MiB)".into(),
                series: rss,
            },
            Panel {
                title: "CPU (%)".into(),
                series: cpu,
            },
            Panel {
                title: "bridge loop latency p99, worst bridge (ms)".into(),
                series: vec![("p99".into(), per_min(p99))],
            },
            Panel {
                title: "dropped messages per minute".into(),
                series: vec![(
                    "dropped".into(),
                    per_min(&dropped.iter().map(|d| *d as f64).collect::<Vec<_>>()),
                )],
            },
        ],
    )?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_results(
    a: &SoakArgs,
    duration: Duration,
    uavs: &[u32],
    samples: Vec<Sample>,
    mission_times: Vec<f64>,
    mock_dropped: &[(f64, u64)],
    collisions: u64,
    detections: u64,
) -> Result<()> {
    let mut csv = String::from("t_s,process,cpu_s,rss_kib\n");
    let mut by_proc: BTreeMap<String, Vec<&Sample>> = BTreeMap::new();
    for s in &samples {
        csv.push_str(&format!(
            "{:.1},{},{:.3},{}\n",
            s.t_s, s.process, s.cpu_s, s.rss_kib
        ));
        by_proc.entry(s.process.clone()).or_default().push(s);
    }
    std::fs::write(a.out.join("soak.csv"), csv).context("write soak.csv")?;
    let warm = a.warmup_min * 60.0;
    let end = duration.as_secs_f64();
    let judged = end >= warm + 120.0;
    let verdicts = rss_verdicts(&by_proc, warm, end, judged);
    let (p99, dropped, setpoints) = per_minute(&a.out, uavs, end, mock_dropped);
    let flat = judged.then(|| !verdicts.is_empty() && verdicts.iter().all(|v| v.flat));
    // The last minute every bridge has reported (its stats line may come after the soak's end).
    let last_minute_setpoints = setpoints.iter().rev().take(2).copied().max().unwrap_or(0);
    let summary = SoakSummary {
        duration_s: end,
        missions_completed: mission_times.len() as u64,
        mission_times_s: mission_times,
        collisions,
        detections,
        rss_flat_within_5_pct: flat,
        loop_p99_ms_max: p99.iter().copied().fold(0.0, f64::max),
        loop_p99_ms_per_min: p99.clone(),
        dropped_per_min: dropped.clone(),
        setpoints_per_min: setpoints,
        // Still flying at the end: every bridge streamed setpoints in the last whole minute.
        ok: flat != Some(false)
            && collisions == 0
            && last_minute_setpoints >= uavs.len() as u64 * 50 * 50,
        processes: verdicts,
    };
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_vec_pretty(&summary)?,
    )
    .context("write summary.json")?;
    let md = markdown(&summary);
    std::fs::write(a.out.join("summary.md"), &md).context("write summary.md")?;
    println!("{md}");

    draw(&a.out, &by_proc, &p99, &dropped)?;
    println!(
        "wrote {} (soak.csv, summary.json/.md, soak.png/.svg, logs)",
        a.out.display()
    );
    if !summary.ok {
        bail!("soak failed: see {}", a.out.join("summary.md").display());
    }
    Ok(())
}

fn markdown(s: &SoakSummary) -> String {
    let mut md = format!(
        "# Soak: {:.0} min, {} missions, {} collisions, {} detections\n\n",
        s.duration_s / 60.0,
        s.missions_completed,
        s.collisions,
        s.detections
    );
    md.push_str(
        "| process | RSS after warm-up (MiB) | RSS at the end (MiB) | growth | CPU (mean %) |\n",
    );
    md.push_str("| --- | --- | --- | --- | --- |\n");
    for p in &s.processes {
        md.push_str(&format!(
            "| {} | {} | {:.1} | {} | {:.1} |\n",
            p.process,
            p.rss_after_warmup_mib
                .map_or("-".to_string(), |r| format!("{r:.1}")),
            p.rss_last_mib,
            p.growth_pct
                .map_or("-".to_string(), |g| format!("{g:+.1} %")),
            p.cpu_pct_mean
        ));
    }
    let mission_mean = if s.mission_times_s.is_empty() {
        0.0
    } else {
        s.mission_times_s.iter().sum::<f64>() / s.mission_times_s.len() as f64
    };
    md.push_str(&format!(
        "\n- RSS flat within 5 % after warm-up: **{}**\n- bridge loop latency p99 (worst bridge, worst minute): {:.2} ms\n- dropped messages: {} in total ({} in the worst minute)\n- mission time: {:.1} s mean\n- setpoints in the last minute (all UAVs): {} (still flying: {})\n",
        match s.rss_flat_within_5_pct {
            Some(true) => "met",
            Some(false) => "NOT met",
            None => "not judged (the run is shorter than --warmup-min + 2 min)",
        },
        s.loop_p99_ms_max,
        s.dropped_per_min.iter().sum::<u64>(),
        s.dropped_per_min.iter().max().copied().unwrap_or(0),
        mission_mean,
        s.setpoints_per_min.iter().rev().take(2).copied().max().unwrap_or(0),
        if s.ok { "yes" } else { "check" },
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_units_and_bad_ones_are_named() {
        assert_eq!(
            parse_duration("30m").expect("30m"),
            Duration::from_secs(1800)
        );
        assert_eq!(parse_duration("90s").expect("90s"), Duration::from_secs(90));
        assert_eq!(parse_duration("1h").expect("1h"), Duration::from_secs(3600));
        assert_eq!(parse_duration("45").expect("45"), Duration::from_secs(45));
        for bad in ["", "m", "10x", "-5m", "NaNm"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn loop_stats_are_read_from_a_bridges_stats_file() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("b.stats.jsonl");
        std::fs::write(
            &p,
            "{\"uav\":1,\"t_s\":60,\"ticks\":3000,\"p50_us\":80,\"p99_us\":412,\"max_us\":900,\"setpoints\":3000,\"px4_frames_in\":9000,\"px4_bad_frames\":2,\"swarm_rejected\":1}\nnot json\n",
        )
        .expect("write");
        assert_eq!(loop_stats(&p), vec![(412, 3, 3000)]);
    }

    #[test]
    fn this_process_can_be_sampled() {
        let (cpu, rss) = proc_sample(std::process::id()).expect("/proc");
        assert!(cpu >= 0.0 && rss > 0);
    }
}

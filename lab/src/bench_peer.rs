//! `laei bench peer`: `laei bridge` side by side with a MAVSDK-Python script (issue #6).
//!
//! One `laei mock-px4` world with the two vehicles of `config/bench-peer.toml`, in one run:
//! UAV 1 flown by `laei bridge` (the learned policy and the safety filter), UAV 2 by
//! `scripts/mavsdk_offboard.py` (MAVSDK: a Python process and the `mavsdk_server` it starts),
//! both streaming velocity setpoints at `[control] setpoint_rate_hz`. Once the mock reports both
//! armed in OFFBOARD, a window of `--seconds` starts: /proc is sampled for each side's CPU
//! (utime + stime) and RSS (VmRSS; VmHWM at the end), and at its end the mock's status tells
//! where each vehicle is. The mock's tlogs, which stamp every frame on arrival, give each side's
//! setpoint rate and the jitter of their inter-arrival gaps within the window. Beside them runs
//! `laei bench floor` at the setpoint rate (the bridge's runtime and clock with no work): what
//! waking that often costs on the machine, printed as its floor.

use anyhow::{Context, Result, bail};
use laei_config::Fleet;
use laei_transforms::{NedPos, Transform};
use mavlink::dialects::common::MavMessage;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::stats::percentile;
use processes::{Peer, Running};

mod processes;

#[derive(clap::Args, Debug)]
pub struct PeerArgs {
    /// Length of the measured window (both sides armed in OFFBOARD, streaming).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// The two-UAV fleet: UAV 1 flown by the bridge, UAV 2 by the MAVSDK script.
    #[arg(long, default_value = "config/bench-peer.toml")]
    pub fleet: PathBuf,
    /// A Python with MAVSDK installed, one per MAVSDK side (repeatable; UAV 2, 3, … of the
    /// fleet). `scripts/bench-peer.sh` makes the venvs.
    #[arg(long, required = true)]
    pub python: Vec<PathBuf>,
    /// The MAVSDK side's mission script.
    #[arg(long, default_value = "scripts/mavsdk_offboard.py")]
    pub script: PathBuf,
    /// How long both sides may take to get armed in OFFBOARD before the window.
    #[arg(long, default_value_t = 60.0)]
    pub ready_timeout: f64,
    /// Interval of the /proc samples.
    #[arg(long, default_value_t = 0.5)]
    pub sample_s: f64,
    #[arg(long, default_value = "out/bench-peer")]
    pub out: PathBuf,
}

#[cfg(test)]
use crate::procfs::status_kb;
use crate::procfs::{ProcSample, parse_stat, proc_sample};

/// The live children of `pid` (MAVSDK-Python's `mavsdk_server`).
fn children(pid: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut out: Vec<u32> = dir
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|c| {
            std::fs::read_to_string(format!("/proc/{c}/stat"))
                .ok()
                .and_then(|s| parse_stat(&s))
                .is_some_and(|(_, ppid)| ppid == pid)
        })
        .collect();
    out.sort_unstable();
    out
}

fn proc_name(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// One process's CPU and memory over the window.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub(crate) struct ProcUse {
    pub name: String,
    pub pid: u32,
    /// CPU seconds (user + system) per minute of the window.
    pub cpu_s_per_min: f64,
    pub cpu_pct: f64,
    /// CPU seconds from its start to the start of the window (start-up, connecting, arming).
    pub cpu_s_before_window: f64,
    pub rss_mean_mib: f64,
    pub rss_max_mib: f64,
    /// VmHWM at the end of the window: the peak resident set over the process's life.
    pub hwm_mib: f64,
}

/// Samples of one process across the window.
#[derive(Debug)]
struct Tracker {
    name: String,
    pid: u32,
    first: Option<ProcSample>,
    last: Option<ProcSample>,
    rss: Vec<u64>,
}

impl Tracker {
    fn new(name: &str, pid: u32) -> Self {
        Self {
            name: name.to_string(),
            pid,
            first: None,
            last: None,
            rss: Vec::new(),
        }
    }

    fn sample(&mut self) {
        if let Some(s) = proc_sample(self.pid) {
            self.first.get_or_insert(s);
            self.rss.push(s.rss_kb);
            self.last = Some(s);
        }
    }

    fn result(&self, wall_s: f64) -> Result<ProcUse> {
        let (Some(a), Some(b)) = (self.first, self.last) else {
            bail!("no /proc sample of {} (pid {})", self.name, self.pid);
        };
        let mib = |kb: u64| kb as f64 / 1024.0;
        let cpu = b.cpu_s - a.cpu_s;
        Ok(ProcUse {
            name: self.name.clone(),
            pid: self.pid,
            cpu_s_per_min: cpu * 60.0 / wall_s,
            cpu_pct: 100.0 * cpu / wall_s,
            cpu_s_before_window: a.cpu_s,
            rss_mean_mib: mib(self.rss.iter().sum::<u64>()) / self.rss.len().max(1) as f64,
            rss_max_mib: mib(self.rss.iter().copied().max().unwrap_or(0)),
            hwm_mib: mib(b.hwm_kb),
        })
    }
}

/// The sum of a side's processes (MAVSDK: Python + mavsdk_server). RSS mean and max are of the
/// summed samples; the peak is the sum of the peaks (an upper bound).
fn total(name: &str, parts: &[ProcUse]) -> ProcUse {
    let sum = |f: fn(&ProcUse) -> f64| parts.iter().map(f).sum::<f64>();
    ProcUse {
        name: match parts {
            [one] => one.name.clone(),
            _ => name.to_string(),
        },
        pid: 0,
        cpu_s_per_min: sum(|p| p.cpu_s_per_min),
        cpu_pct: sum(|p| p.cpu_pct),
        cpu_s_before_window: sum(|p| p.cpu_s_before_window),
        rss_mean_mib: sum(|p| p.rss_mean_mib),
        rss_max_mib: sum(|p| p.rss_max_mib),
        hwm_mib: sum(|p| p.hwm_mib),
    }
}

/// Setpoints on the wire: SET_POSITION_TARGET_LOCAL_NED as the mock received them.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub(crate) struct WireStats {
    pub setpoints: usize,
    pub rate_hz: f64,
    pub gap_mean_ms: f64,
    pub gap_std_ms: f64,
    pub gap_p50_ms: f64,
    pub gap_p99_ms: f64,
    pub gap_max_ms: f64,
    /// |gap − nominal period|.
    pub jitter_p50_ms: f64,
    pub jitter_p99_ms: f64,
}

/// Statistics of arrival times (ms) against the nominal period (ms).
pub(crate) fn wire_stats(times_ms: &[f64], nominal_ms: f64) -> Option<WireStats> {
    if times_ms.len() < 3 {
        return None;
    }
    let mut gaps: Vec<f64> = times_ms.windows(2).map(|w| w[1] - w[0]).collect();
    let n = gaps.len() as f64;
    let mean = gaps.iter().sum::<f64>() / n;
    let std = (gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / n).sqrt();
    let mut dev: Vec<f64> = gaps.iter().map(|g| (g - nominal_ms).abs()).collect();
    gaps.sort_by(f64::total_cmp);
    dev.sort_by(f64::total_cmp);
    let span_s = (times_ms[times_ms.len() - 1] - times_ms[0]) / 1000.0;
    Some(WireStats {
        setpoints: times_ms.len(),
        rate_hz: n / span_s,
        gap_mean_ms: mean,
        gap_std_ms: std,
        gap_p50_ms: percentile(&gaps, 0.5),
        gap_p99_ms: percentile(&gaps, 0.99),
        gap_max_ms: percentile(&gaps, 1.0),
        jitter_p50_ms: percentile(&dev, 0.5),
        jitter_p99_ms: percentile(&dev, 0.99),
    })
}

/// Arrival times (ms, Unix) of the setpoints in a tlog between `from` and `to` (Unix µs).
fn setpoint_times(tlog: &Path, from_us: u64, to_us: u64) -> Result<Vec<f64>> {
    let bytes = std::fs::read(tlog).with_context(|| format!("read {}", tlog.display()))?;
    let (frames, _) = laei_link::tlog::read_tlog(&bytes);
    Ok(frames
        .iter()
        .filter(|(t, f)| {
            (from_us..=to_us).contains(t)
                && matches!(f.msg, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))
        })
        .map(|(t, _)| *t as f64 / 1000.0)
        .collect())
}

fn unix_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Where a vehicle is at the end of the window, from the mock's status.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub(crate) struct Outcome {
    pub mode: String,
    pub armed: bool,
    pub distance_to_goal_m: f64,
    pub altitude_m: f64,
    pub reached_goal: bool,
    pub collisions: u64,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Side {
    pub side: String,
    pub uav: u32,
    pub processes: Vec<ProcUse>,
    pub total: ProcUse,
    pub wire: WireStats,
    pub outcome: Outcome,
}

#[derive(Debug, Serialize)]
struct Summary {
    date_unix_s: u64,
    window_s: f64,
    setpoint_rate_hz: f64,
    machine: Machine,
    versions: Versions,
    /// `laei bench floor` at the setpoint rate over the same window: what waking that often
    /// costs on this machine before any work.
    floor: ProcUse,
    sides: Vec<Side>,
    targets: Vec<Target>,
}

#[derive(Debug, Serialize)]
struct Machine {
    cpus: usize,
    cpu_model: String,
    kernel: String,
    load_before: String,
    load_after: String,
}

#[derive(Debug, Serialize)]
struct Versions {
    laei: String,
    mavsdk: String,
    python: String,
}

#[derive(Debug, Serialize, Clone)]
pub(crate) struct Target {
    pub what: String,
    pub measured: String,
    pub met: bool,
}

/// The targets: the bridge uses at least 5× less CPU per minute than the MAVSDK side,
/// and no more RSS (mean over the window, and peak).
pub(crate) fn targets(bridge: &ProcUse, mavsdk: &ProcUse) -> Vec<Target> {
    let ratio = mavsdk.cpu_s_per_min / bridge.cpu_s_per_min.max(1e-9);
    vec![
        Target {
            what: "CPU: bridge ≥ 5× less per minute".into(),
            measured: format!(
                "{ratio:.1}× ({:.2} vs {:.2} CPU s/min)",
                bridge.cpu_s_per_min, mavsdk.cpu_s_per_min
            ),
            met: ratio >= 5.0,
        },
        Target {
            what: "RSS: bridge ≤ (mean over the window)".into(),
            measured: format!(
                "{:.1} vs {:.1} MiB ({:.2}×)",
                bridge.rss_mean_mib,
                mavsdk.rss_mean_mib,
                mavsdk.rss_mean_mib / bridge.rss_mean_mib.max(1e-9)
            ),
            met: bridge.rss_mean_mib <= mavsdk.rss_mean_mib,
        },
        Target {
            what: "RSS: bridge ≤ (peak, VmHWM)".into(),
            measured: format!("{:.1} vs {:.1} MiB", bridge.hwm_mib, mavsdk.hwm_mib),
            met: bridge.hwm_mib <= mavsdk.hwm_mib,
        },
    ]
}

pub(crate) fn markdown_table(sides: &[Side]) -> String {
    let mut s = String::from(
        "| side | process | CPU s/min | CPU % | RSS MiB mean / peak (VmHWM) | setpoints Hz | \
         gap p50 / p99 / max ms | jitter p50 / p99 ms | gap std ms | reached goal |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for side in sides {
        let w = &side.wire;
        let o = &side.outcome;
        let mut rows: Vec<&ProcUse> = Vec::new();
        if side.processes.len() > 1 {
            rows.extend(side.processes.iter());
        }
        rows.push(&side.total);
        for (k, p) in rows.iter().enumerate() {
            let last = k + 1 == rows.len();
            let wire = if last {
                format!(
                    "{:.2} | {:.2} / {:.2} / {:.2} | {:.2} / {:.2} | {:.2} | {} ({:.2} m, {}{})",
                    w.rate_hz,
                    w.gap_p50_ms,
                    w.gap_p99_ms,
                    w.gap_max_ms,
                    w.jitter_p50_ms,
                    w.jitter_p99_ms,
                    w.gap_std_ms,
                    if o.reached_goal { "yes" } else { "no" },
                    o.distance_to_goal_m,
                    o.mode,
                    if o.armed { ", armed" } else { "" },
                )
            } else {
                "| | | | ".to_string()
            };
            let process = if last && side.processes.len() > 1 {
                "**sum**".to_string()
            } else {
                p.name.clone()
            };
            s.push_str(&format!(
                "| {} | {} | {:.2} | {:.1} | {:.1} / {:.1} | {wire} |\n",
                side.side, process, p.cpu_s_per_min, p.cpu_pct, p.rss_mean_mib, p.hwm_mib,
            ));
        }
    }
    s
}

fn load_avg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_default()
}

fn kernel() -> String {
    std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// The vehicle of `status` with fleet id `id`.
fn vehicle(status: &serde_json::Value, id: u32) -> Option<&serde_json::Value> {
    status["vehicles"]
        .as_array()?
        .iter()
        .find(|v| v["id"].as_u64() == Some(u64::from(id)))
}

fn in_offboard(status: &serde_json::Value, id: u32) -> bool {
    vehicle(status, id)
        .is_some_and(|v| v["armed"].as_bool() == Some(true) && v["mode"] == "OFFBOARD")
}

fn outcome(status: &serde_json::Value, id: u32, goal_world: NedPos, reach_m: f64) -> Outcome {
    let Some(v) = vehicle(status, id) else {
        return Outcome::default();
    };
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let pos = NedPos::new(f("north"), f("east"), f("down"));
    let d = pos.horizontal_distance(goal_world);
    let mode = v["mode"].as_str().unwrap_or("?").to_string();
    let armed = v["armed"].as_bool().unwrap_or(false);
    Outcome {
        reached_goal: d <= reach_m && armed && mode == "OFFBOARD",
        mode,
        armed,
        distance_to_goal_m: d,
        altitude_m: -pos.down,
        collisions: v["collisions"].as_u64().unwrap_or(0),
    }
}

pub async fn run(a: PeerArgs) -> Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    // On a signal `fly` is dropped, and with it the guards that end every child.
    tokio::select! {
        r = fly(&a) => r,
        _ = tokio::signal::ctrl_c() => bail!("interrupted"),
        _ = term.recv() => bail!("terminated"),
    }
}

/// Flies the bench: every side started and armed in OFFBOARD, the window measured, every process
/// stopped, then the summary printed and written.
async fn fly(a: &PeerArgs) -> Result<()> {
    let exe = std::env::current_exe()?;
    let fleet = load_fleet(a)?;
    let rate = fleet.control.setpoint_rate_hz;
    let world = Transform::new(
        fleet.transform.scale_m,
        fleet.transform.heading_deg,
        0.0,
        0.0,
        fleet.transform.altitude_m,
        fleet.transform.time_scale,
    )?;
    let mut peers = Peer::all(a, &fleet).await;
    let load_before = load_avg();

    let mut running = Running::start(a, &exe, &fleet, &mut peers).await?;
    // Every vehicle armed in OFFBOARD: the window starts.
    let ready_s = running.wait_for_offboard(a, &fleet, &mut peers).await?;
    let trackers = running.trackers(&mut peers)?;
    eprintln!(
        "all armed in OFFBOARD after {ready_s:.1} s; measuring {:.0} s…",
        a.seconds
    );
    let window = measure(a, trackers, running.ready.control).await?;
    let load_after = load_avg();
    running.stop(&mut peers).await;

    let (floor, sides) = sides(a, &fleet, &peers, &window, &world)?;
    let mut targets = Vec::new();
    for (p, side) in peers.iter().zip(&sides[1..]) {
        for mut t in self::targets(&sides[0].total, &side.total) {
            t.what = format!("{} — vs MAVSDK {}", t.what, p.mavsdk);
            targets.push(t);
        }
    }
    let summary = Summary {
        date_unix_s: window.to_us / 1_000_000,
        window_s: window.wall,
        setpoint_rate_hz: rate,
        machine: Machine {
            cpus: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(0),
            cpu_model: cpu_model(),
            kernel: kernel(),
            load_before,
            load_after,
        },
        versions: Versions {
            laei: env!("CARGO_PKG_VERSION").into(),
            mavsdk: peers
                .iter()
                .map(|p| p.mavsdk.clone())
                .collect::<Vec<_>>()
                .join(", "),
            python: peers
                .first()
                .map(|p| p.python_version.clone())
                .unwrap_or_default(),
        },
        floor,
        sides,
        targets,
    };
    let md = render(&summary);
    println!("\n{md}");
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_vec_pretty(&summary)?,
    )?;
    std::fs::write(a.out.join("summary.md"), md)?;
    eprintln!("wrote {}/summary.json and summary.md", a.out.display());
    Ok(())
}

/// The fleet, checked against the arguments (one bridge and one UAV per `--python`, the script
/// there), with OUT created and cleared of an earlier run's tlogs and summaries.
fn load_fleet(a: &PeerArgs) -> Result<Fleet> {
    let fleet = Fleet::load(&a.fleet)?;
    anyhow::ensure!(!a.python.is_empty(), "no --python for a MAVSDK side");
    anyhow::ensure!(
        fleet.uavs.len() == 1 + a.python.len(),
        "{} has {} UAVs; the peer bench flies one bridge and one UAV per --python ({})",
        a.fleet.display(),
        fleet.uavs.len(),
        a.python.len()
    );
    anyhow::ensure!(a.script.exists(), "no MAVSDK script {}", a.script.display());
    std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    // Nothing of an earlier run may pass for this one's.
    for u in &fleet.uavs {
        let _ = std::fs::remove_file(a.out.join(format!("vehicle-{}.tlog", u.id)));
    }
    for f in ["summary.json", "summary.md"] {
        let _ = std::fs::remove_file(a.out.join(f));
    }
    Ok(fleet)
}

/// The measured window: the /proc trackers of each side (the bridge, the floor, then each
/// MAVSDK side), its span and the mock's status at its end.
#[derive(Debug)]
struct Window {
    trackers: Vec<Vec<Tracker>>,
    /// Its start and end, Unix µs.
    from_us: u64,
    to_us: u64,
    /// Its length, s.
    wall: f64,
    status: serde_json::Value,
}

/// Samples every tracker each `--sample-s` for `--seconds`, then asks the mock (at `control`)
/// where every vehicle is.
async fn measure(
    a: &PeerArgs,
    mut trackers: Vec<Vec<Tracker>>,
    control: std::net::SocketAddr,
) -> Result<Window> {
    let from_us = unix_us();
    let t0 = Instant::now();
    let sample_all = |trackers: &mut Vec<Vec<Tracker>>| {
        for t in trackers.iter_mut().flatten() {
            t.sample();
        }
    };
    sample_all(&mut trackers);
    let period = Duration::from_secs_f64(a.sample_s);
    let mut next = t0 + period;
    let window = Duration::from_secs_f64(a.seconds);
    while t0.elapsed() < window {
        tokio::time::sleep_until((next.min(t0 + window)).into()).await;
        next += period;
        sample_all(&mut trackers);
    }
    let wall = t0.elapsed().as_secs_f64();
    let to_us = unix_us();
    let status = crate::demo::control(control, &serde_json::json!({"cmd": "status"})).await?;
    Ok(Window {
        trackers,
        from_us,
        to_us,
        wall,
        status,
    })
}

/// The floor's use over the window, and each side's: its processes, its setpoints on the wire
/// (from the mock's tlogs) and where its vehicle ended; the bridge first.
fn sides(
    a: &PeerArgs,
    fleet: &Fleet,
    peers: &[Peer],
    w: &Window,
    world: &Transform,
) -> Result<(ProcUse, Vec<Side>)> {
    let bridge_uav = &fleet.uavs[0];
    let reach_m = world.len_to_m(fleet.mission.goal_radius);
    let nominal_ms = 1000.0 / fleet.control.setpoint_rate_hz;
    let wire = |id: u32| -> Result<WireStats> {
        let times = setpoint_times(
            &a.out.join(format!("vehicle-{id}.tlog")),
            w.from_us,
            w.to_us,
        )?;
        wire_stats(&times, nominal_ms)
            .with_context(|| format!("UAV {id}: only {} setpoints in the window", times.len()))
    };
    let uses = |t: &[Tracker]| {
        t.iter()
            .map(|t| t.result(w.wall))
            .collect::<Result<Vec<_>>>()
    };
    let bridge_use = uses(&w.trackers[0])?;
    let floor_use = uses(&w.trackers[1])?.remove(0);
    let mut sides = vec![Side {
        side: "laei bridge (policy + safety filter)".into(),
        uav: bridge_uav.id,
        total: bridge_use[0].clone(),
        processes: bridge_use,
        wire: wire(bridge_uav.id)?,
        outcome: outcome(
            &w.status,
            bridge_uav.id,
            world.to_ned(bridge_uav.goal()),
            reach_m,
        ),
    }];
    for (p, t) in peers.iter().zip(&w.trackers[2..]) {
        let u = uses(t)?;
        sides.push(Side {
            side: format!("MAVSDK-Python {}", flavour(&p.mavsdk)),
            uav: p.uav,
            total: total("MAVSDK total", &u),
            processes: u,
            wire: wire(p.uav)?,
            outcome: outcome(
                &w.status,
                p.uav,
                world.to_ned(fleet.uavs[p.index].goal()),
                reach_m,
            ),
        });
    }
    Ok((floor_use, sides))
}

/// How a MAVSDK-Python version is built: up to 3.x a gRPC client of `mavsdk_server`, from 4.0
/// the native library in-process.
fn flavour(version: &str) -> String {
    if version.starts_with(|c: char| c >= '4') {
        format!("{version} (native, in-process)")
    } else {
        format!("{version} (gRPC + mavsdk_server)")
    }
}

fn render(s: &Summary) -> String {
    let mut md = format!(
        "{} s window, setpoints at {} Hz; {} CPUs ({}), kernel {}; load average {} before, {} \
         after; laei {}, MAVSDK-Python {}, Python {}\n\n",
        (s.window_s * 10.0).round() / 10.0,
        s.setpoint_rate_hz,
        s.machine.cpus,
        s.machine.cpu_model,
        s.machine.kernel,
        s.machine.load_before,
        s.machine.load_after,
        s.versions.laei,
        s.versions.mavsdk,
        s.versions.python,
    );
    md.push_str(&markdown_table(&s.sides));
    md.push_str(&floor_note(&s.floor, s.setpoint_rate_hz, &s.sides));
    md.push_str("\n| target | measured | |\n| --- | --- | --- |\n");
    for t in &s.targets {
        md.push_str(&format!(
            "| {} | {} | {} |\n",
            t.what,
            t.measured,
            if t.met { "met" } else { "**not met**" }
        ));
    }
    md
}

/// The floor beside the table: what a process pays here only to wake at the setpoint rate, and
/// each side's CPU above it.
fn floor_note(floor: &ProcUse, rate_hz: f64, sides: &[Side]) -> String {
    let above = sides
        .iter()
        .map(|s| {
            format!(
                "{} {:.2}",
                s.side,
                s.total.cpu_s_per_min - floor.cpu_s_per_min
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    format!(
        "\nMachine floor: `laei bench floor --hz {rate_hz}` (the bridge's runtime and setpoint \
         clock, no work) used {:.2} CPU s/min in the same window, {:.1} MiB. Above it, in CPU \
         s/min: {above}.\n",
        floor.cpu_s_per_min, floor.rss_mean_mib
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_line_with_spaces_in_the_name() {
        // pid (comm) state ppid … utime(14) stime(15)
        let line = "4242 (mavsdk server) S 4200 4242 4200 0 -1 4194560 1 0 0 0 250 75 0 0 20 0";
        assert_eq!(parse_stat(line), Some((325, 4200)));
        assert_eq!(parse_stat("garbage"), None);
    }

    #[test]
    fn status_fields() {
        let s = "Name:\tx\nVmHWM:\t   20480 kB\nVmRSS:\t   10240 kB\n";
        assert_eq!(status_kb(s, "VmRSS:"), 10240);
        assert_eq!(status_kb(s, "VmHWM:"), 20480);
        assert_eq!(status_kb(s, "VmSwap:"), 0);
    }

    #[test]
    fn this_process_is_measurable() {
        let me = std::process::id();
        let s = proc_sample(me).expect("own /proc");
        assert!(s.rss_kb > 0 && s.hwm_kb >= s.rss_kb);
        let parent = std::fs::read_to_string(format!("/proc/{me}/stat"))
            .ok()
            .and_then(|s| parse_stat(&s))
            .map(|(_, ppid)| ppid)
            .expect("ppid");
        assert!(children(parent).contains(&me));
    }

    #[test]
    fn a_steady_stream_has_no_jitter() {
        let t: Vec<f64> = (0..51).map(|i| 1000.0 + 20.0 * i as f64).collect();
        let w = wire_stats(&t, 20.0).expect("stats");
        assert_eq!(w.setpoints, 51);
        assert!((w.rate_hz - 50.0).abs() < 1e-9);
        assert!((w.gap_mean_ms - 20.0).abs() < 1e-9);
        assert!(w.gap_std_ms < 1e-9 && w.jitter_p99_ms < 1e-9);
    }

    #[test]
    fn one_late_setpoint_shows_in_the_tail() {
        // 100 gaps of 20 ms, one of them 30 ms and the next 10 ms (the one after catches up).
        let mut t = vec![0.0];
        for i in 0..100 {
            let g = match i {
                50 => 30.0,
                51 => 10.0,
                _ => 20.0,
            };
            t.push(t[t.len() - 1] + g);
        }
        let w = wire_stats(&t, 20.0).expect("stats");
        assert!((w.rate_hz - 50.0).abs() < 1e-9);
        assert_eq!(w.gap_max_ms, 30.0);
        assert_eq!(w.jitter_p50_ms, 0.0);
        assert_eq!(w.jitter_p99_ms, 10.0);
        assert!((w.gap_std_ms - (200.0f64 / 100.0).sqrt()).abs() < 1e-9);
        assert!(wire_stats(&[1.0, 2.0], 20.0).is_none());
    }

    #[test]
    fn targets_are_judged_honestly() {
        let p = |cpu: f64, rss: f64| ProcUse {
            cpu_s_per_min: cpu,
            rss_mean_mib: rss,
            hwm_mib: rss,
            ..Default::default()
        };
        let t = targets(&p(1.0, 20.0), &p(6.0, 60.0));
        assert!(t.iter().all(|t| t.met), "{t:?}");
        let t = targets(&p(2.0, 20.0), &p(6.0, 10.0));
        assert!(t.iter().all(|t| !t.met), "{t:?}");
        assert!(t[0].measured.starts_with("3.0×"));
    }

    #[test]
    fn sums_of_a_side() {
        let a = ProcUse {
            cpu_s_per_min: 1.5,
            rss_mean_mib: 30.0,
            hwm_mib: 32.0,
            ..Default::default()
        };
        let s = total("t", &[a.clone(), a]);
        assert_eq!(
            (s.cpu_s_per_min, s.rss_mean_mib, s.hwm_mib),
            (3.0, 60.0, 64.0)
        );
    }

    #[test]
    fn the_outcome_reads_the_mock_status() {
        let st = serde_json::json!({"vehicles": [
            {"id": 2, "mode": "OFFBOARD", "armed": true, "north": 13.4, "east": 12.1,
             "down": -5.0, "collisions": 0}
        ]});
        let o = outcome(&st, 2, NedPos::new(13.5, 12.0, -5.0), 0.5);
        assert!(o.reached_goal && (o.altitude_m - 5.0).abs() < 1e-9);
        assert!(in_offboard(&st, 2) && !in_offboard(&st, 1));
        let far = outcome(&st, 2, NedPos::new(0.0, 0.0, -5.0), 0.5);
        assert!(!far.reached_goal);
        assert_eq!(outcome(&st, 7, NedPos::default(), 0.5), Outcome::default());
    }
}

//! `laei mock-px4`: the simulated PX4 world as a process, on PX4 SITL's ports.

use anyhow::{Context, Result, bail};
use laei_config::Fleet;
use laei_mock_px4::{Faults, MockOptions};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct MockArgs {
    /// The fleet file (vehicles, starts, obstacles).
    #[arg(long, conflicts_with = "vehicles")]
    pub fleet: Option<PathBuf>,
    /// Fly N vehicles on a grid, without a fleet file.
    #[arg(long)]
    pub vehicles: Option<usize>,
    /// Vehicle i listens on UDP LISTEN_BASE+i (PX4 SITL: 14580); 0 picks free ports.
    #[arg(long, default_value_t = 14580)]
    pub listen_base: u16,
    /// Vehicle i sends to REMOTE_HOST:REMOTE_BASE+i (PX4 SITL: 14540) until a peer talks to it.
    /// Vehicle i sends its onboard link to UDP REMOTE_BASE+i on REMOTE_HOST (PX4 SITL:
    /// 14540, where `laei bridge` listens); 0: no fixed peer, it answers whoever talks to it.
    #[arg(long, default_value_t = 14540)]
    pub remote_base: u16,
    /// The host the onboard links send to (the companion computer's address).
    #[arg(long, default_value = "127.0.0.1", value_name = "HOST")]
    pub remote_host: String,
    /// Vehicle i's GCS link listens on UDP GCS_BASE+i (PX4 SITL: 18570); 0 picks free
    /// ports; a taken port falls back to a free one.
    #[arg(long, default_value_t = 18570)]
    pub gcs_base: u16,
    /// Every vehicle's GCS link streams to HOST:PORT from boot (PX4 SITL: 127.0.0.1:14550,
    /// where QGroundControl listens); `none` (or port 0) streams only to ground stations that
    /// talk to it.
    #[arg(long, default_value = "127.0.0.1:14550")]
    pub gcs_remote: String,
    /// Fault-injection and status socket (TCP, JSON lines).
    #[arg(long, default_value = "127.0.0.1:0")]
    pub control: String,
    /// Record one .tlog per vehicle here.
    #[arg(long)]
    pub tlog_dir: Option<PathBuf>,
    /// Write the ground-truth report (JSON) here on exit.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Kill vehicle ID at T seconds: `--kill 3@10` (repeatable).
    #[arg(long)]
    pub kill: Vec<String>,
    /// Cut vehicle ID's link at T for D seconds: `--cut 2@5:3` (repeatable).
    #[arg(long)]
    pub cut: Vec<String>,
    /// Drop this share of datagrams in both directions, 0..1 (as `laei impair --loss` and
    /// `laei demo --swarm-loss`).
    #[arg(long, default_value_t = 0.0, value_name = "SHARE")]
    pub loss: f64,
    /// Delay every datagram by this many milliseconds.
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Physics rate (Hz).
    #[arg(long, default_value_t = 100.0)]
    pub physics_hz: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Battery drain, fraction of a full battery per second (default 0.001: ~17 min).
    #[arg(long)]
    pub battery_drain_per_s: Option<f64>,
    /// PX4's pre-arm checks pass this many seconds after boot (default 2, as on PX4 SITL;
    /// ARM is refused before); 0 = ready at boot.
    #[arg(long)]
    pub prearm_s: Option<f64>,
}

fn parse_at(s: &str) -> Result<(u32, f64, Option<f64>)> {
    let (id, rest) = s.split_once('@').context("expected ID@SECONDS")?;
    let (at, dur) = match rest.split_once(':') {
        Some((a, d)) => (a, Some(d.parse::<f64>().context("duration")?)),
        None => (rest, None),
    };
    Ok((
        id.parse().context("vehicle id")?,
        at.parse().context("seconds")?,
        dur,
    ))
}

pub fn options(a: &MockArgs) -> Result<MockOptions> {
    let fleet = match (&a.fleet, a.vehicles) {
        (Some(path), _) => Fleet::load(path)?,
        (None, Some(n)) => MockOptions::for_vehicles(n).fleet,
        (None, None) => Fleet::load(std::path::Path::new("fleet.toml"))
            .context("no --fleet or --vehicles, and no ./fleet.toml")?,
    };
    let index_of = |id: u32| {
        fleet
            .uav(id)
            .map(|(i, _)| i)
            .with_context(|| format!("no vehicle with id {id}"))
    };
    let mut faults = Faults {
        loss_pct: a.loss * 100.0,
        latency_ms: a.latency_ms,
        seed: a.seed,
        battery_drain_per_s: a.battery_drain_per_s,
        ..Default::default()
    };
    for k in &a.kill {
        let (id, at, _) = parse_at(k).with_context(|| format!("--kill {k}"))?;
        faults.kill.push((index_of(id)?, at));
    }
    for c in &a.cut {
        let (id, at, dur) = parse_at(c).with_context(|| format!("--cut {c}"))?;
        let Some(dur) = dur else {
            bail!("--cut {c}: expected ID@SECONDS:DURATION")
        };
        faults.cut.push((index_of(id)?, at, dur));
    }
    if !(0.0..=1.0).contains(&a.loss) {
        bail!("--loss = {}: must be a share in [0, 1]", a.loss);
    }
    Ok(MockOptions {
        fleet,
        listen_base: a.listen_base,
        remote_host: a.remote_host.clone(),
        remote_base: a.remote_base,
        gcs_listen_base: a.gcs_base,
        gcs_remote: a.gcs_remote.clone(),
        control: a.control.clone(),
        tlog_dir: a.tlog_dir.clone(),
        physics_hz: a.physics_hz,
        faults,
        duration: a.duration.map(std::time::Duration::from_secs_f64),
        prearm_s: a.prearm_s,
    })
}

pub async fn run(a: MockArgs) -> Result<()> {
    let opts = options(&a)?;
    if let Some(dir) = &opts.tlog_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
    }
    let (tx, rx) = tokio::sync::oneshot::channel();
    let report_path = a.report.clone();
    // Ctrl-C or SIGTERM ends the world like a `shutdown` request: the report is written and
    // the exit is clean.
    let stop = laei_link::signal::shutdown_signal();
    let task = tokio::spawn(laei_mock_px4::run_until(opts, tx, stop));
    if let Ok(ready) = rx.await {
        // One machine-readable line for whoever started us (the demo reads it).
        println!("READY {}", serde_json::to_string(&ready)?);
    }
    let report = task.await.context("mock task")??;
    if let Some(p) = report_path {
        std::fs::write(&p, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("write {}", p.display()))?;
    }
    Ok(())
}

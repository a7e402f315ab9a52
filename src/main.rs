//! `laei`: the companion bridge, the mock PX4, and the loopback demo.

mod bench;
mod bench_peer;
mod bench_policy;
mod demo;
mod demo_chaos;
mod demo_journal;
mod demo_supervisors;
mod eval;
mod eval_plot;
mod figure;
mod fleet_cmd;
mod impair_cmd;
mod launch;
mod logfile;
mod mothership_cmd;
mod plot;
mod policy_serve;
mod procfs;
mod scale;
mod scale_fleet;
mod scale_plot;
mod soak;
mod soak_plot;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use laei_bridge::daemon::DaemonOptions;
use laei_bridge::{Bridge, BridgeConfig};
use laei_config::{ControllerKind, Fleet};
use laei_link::ConnectionSpec;
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "laei",
    version,
    about = "LAEI UAV swarm: companion bridge, mock PX4, loopback demo"
)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info`, `laei_bridge=debug`.
    #[arg(long, global = true, default_value = "info", env = "LAEI_LOG")]
    log: String,
    /// Write the log to this file instead of stderr, rotated by size (FILE.1, FILE.2, …).
    #[arg(long, global = true, value_name = "FILE")]
    log_file: Option<PathBuf>,
    /// Rotate the log file when it would pass this many MiB.
    #[arg(long, global = true, value_name = "MIB", default_value_t = 16)]
    log_max_mib: u64,
    /// Rotated log files kept beside the log file (the oldest is deleted).
    #[arg(long, global = true, value_name = "N", default_value_t = 4)]
    log_keep: u32,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Fly one UAV: the companion-computer daemon beside PX4.
    Bridge(BridgeArgs),
    /// A drop-in for PX4 SITL: N simulated multicopters in one world, on PX4 SITL's ports.
    MockPx4(mock::MockArgs),
    /// Fly the whole mission of fleet.toml on loopback: the mock world, one bridge per UAV.
    Demo(demo::DemoArgs),
    /// Fly for a long time with repeated missions, recording each process's CPU and RSS, the
    /// bridges' loop latency and the drops per minute; plot them; judge RSS growth.
    Soak(soak::SoakArgs),
    /// Paper Table 2: GWO, A*, IG-A*, ORCA, PPO and LAEI on the canonical scenario and random
    /// ones (mean and 95 % interval), a lost-UAV case, figures; optionally the policy on a remote
    /// edge device, and the transfer check through the real processes.
    Eval(eval::EvalArgs),
    /// The policy on the companion computer: answers observations with actions over UDP.
    PolicyServe(policy_serve::PolicyServeArgs),
    /// Measure the bridge loop, setpoint jitter, CPU and memory, and the mock's real-time factor.
    Bench(bench::BenchArgs),
    /// The supervisor: failure detection, recovery, reassignment, η guidance; primary or backup.
    Mothership(mothership_cmd::MothershipArgs),
    /// The operator's console: status, watch, assign, fail, params, goals, start, hold, land, rtl.
    Fleet(fleet_cmd::FleetArgs),
    /// A swarm-link relay: passes every datagram to every other endpoint that has sent one (the
    /// broadcast medium `laei demo` uses, for setups without a broadcast network).
    Relay {
        /// Where the relay listens, IP:PORT: the `[swarm] endpoints` the bridges and motherships
        /// send to; every datagram goes on to everyone who has sent one.
        #[arg(long, default_value = "0.0.0.0:15500", value_name = "IP:PORT")]
        bind: String,
        #[command(flatten)]
        impair: impair_cmd::SwarmImpairArgs,
    },
    /// A two-way UDP proxy that impairs a link (loss, latency, jitter, duplication, reordering, a
    /// cut): put it between a bridge and PX4, or a bridge and the relay, for chaos runs.
    Impair(impair_cmd::ImpairProxyArgs),
    /// Write a new swarm-link signing key.
    Keygen(mothership_cmd::KeygenArgs),
    /// Load: one mothership pair supervising N UAVs (bridge processes) on loopback, for each N;
    /// mission, supervisor round and console latency, recovery, CPU and RSS; table and figures.
    Scale(scale::ScaleArgs),
    /// Paper Table 1 reproduced: coverage before/after recovery and the pairwise-exchange example.
    Table1 {
        /// Random failure cases for the mean.
        #[arg(long, default_value_t = 100)]
        cases: usize,
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
}

#[derive(clap::Args, Debug)]
struct BridgeArgs {
    /// The fleet file.
    #[arg(long, default_value = "fleet.toml")]
    fleet: PathBuf,
    /// This UAV's id in the fleet file.
    #[arg(long)]
    uav: u32,
    /// PX4 link, overriding the fleet file (udpin:, udpout:, tcpin:, tcpout:, serial:PATH:BAUD).
    #[arg(long)]
    px4: Option<String>,
    /// Where to receive swarm state, overriding the fleet file.
    #[arg(long)]
    swarm_bind: Option<String>,
    /// Where to send swarm state (repeatable), overriding the fleet file's [swarm] endpoints.
    #[arg(long = "swarm-endpoint")]
    swarm_endpoints: Vec<String>,
    /// Exit after the vehicle has landed at the end of the mission.
    #[arg(long)]
    exit_after_landing: bool,
    /// Launch without an operator: arm and fly as soon as the launch checklist is go (PX4 SITL,
    /// scripts). Without it the bridge waits on the ground, sending PX4 only its heartbeat, until
    /// the leading mothership sends a launch (`laei fleet launch`).
    #[arg(long)]
    auto_launch: bool,
    /// On a signed swarm link, keep each peer stream's last signing timestamp in this file (read
    /// at start, written every second), so frames captured before a restart are refused after it
    /// as replays (e.g. `/var/lib/laei/swarm-streams`).
    #[arg(long)]
    swarm_state: Option<PathBuf>,
    /// Write the run summary as JSON here on exit.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Which controller flies: the learned `policy` or the deterministic `fallback`
    /// (default: the fleet file's [policy] controller).
    #[arg(long, value_enum)]
    controller: Option<ControllerArg>,
    /// The model directory (policy.onnx + metadata.json), overriding the fleet file's.
    #[arg(long)]
    model: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ControllerArg {
    Policy,
    Fallback,
}

impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Policy => ControllerKind::Policy,
            ControllerArg::Fallback => ControllerKind::Fallback,
        }
    }
}

/// The model directory a fleet file names, relative to the file.
fn model_dir(
    fleet_path: &std::path::Path,
    fleet: &Fleet,
    over: Option<&std::path::Path>,
) -> PathBuf {
    match over {
        Some(p) => p.to_path_buf(),
        None => relative_to(fleet_path, &fleet.policy.model),
    }
}

/// Loads the learned policy, or says clearly why it cannot fly.
fn load_policy(dir: &std::path::Path) -> Result<laei_policy::Policy> {
    laei_policy::Policy::load_dir(dir).with_context(|| {
        format!(
            "cannot load the policy from {} (train one with training/train.sh, or fly the \
             deterministic controller with --controller fallback)",
            dir.display()
        )
    })
}

mod mock {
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
        let stop = super::shutdown_signal();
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
}

/// The swarm link's key named by `[swarm] key_file` (relative to the fleet file), if any.
pub fn swarm_key(fleet_path: &Path, fleet: &Fleet) -> Result<Option<laei_proto::SigningKey>> {
    if fleet.swarm.key_file.trim().is_empty() {
        if !fleet.swarm.allow_unsigned {
            anyhow::bail!(
                "{}: the swarm link is unsigned ([swarm] key_file is empty): anyone who can send to \
                 the swarm port could lead the swarm. Set key_file (`laei keygen swarm.key`), or \
                 `allow_unsigned = true` under [swarm] for a lab",
                fleet_path.display()
            );
        }
        tracing::warn!("swarm link unsigned ([swarm] allow_unsigned = true): for a lab only");
        return Ok(None);
    }
    let path = relative_to(fleet_path, &fleet.swarm.key_file);
    let key = laei_proto::SigningKey::load(&path)
        .with_context(|| format!("[swarm] key_file in {}", fleet_path.display()))?;
    tracing::info!(
        "swarm key {} (fingerprint {})",
        path.display(),
        key.fingerprint()
    );
    Ok(Some(key))
}

pub use laei_config::relative_to;

/// Ctrl-C or SIGTERM (systemd's stop), whichever comes first: the daemons end on it as on a
/// `shutdown` request, writing their summaries and reports.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        let mut term =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = async {
                match term.as_mut() {
                    Some(t) => { t.recv().await; }
                    None => std::future::pending::<()>().await,
                }
            } => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// `laei fleet status | head -1`: once the reader has closed the pipe, printing to stdout fails
/// and `println!` panics. The reader had what it wanted: exit quietly, as a Unix tool killed by
/// SIGPIPE would, instead of a panic message and status 101. Every other panic is reported as
/// before.
fn quiet_broken_pipe() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if msg.contains("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        report(info)
    }));
}

/// Logs go through a non-blocking writer: a writer thread owns stderr or the log file, the loops
/// only queue lines (dropping them, counted by tracing-appender, if 128 000 are queued), so a slow
/// disk or a stalled pipe never holds up the setpoint loop. A log file is rotated by size
/// ([`logfile::RotatingFile`]) so a flood cannot fill the companion computer's disk. The guard
/// flushes what is queued at exit.
fn init_logging(cli: &Cli) -> Result<tracing_appender::non_blocking::WorkerGuard> {
    let filter = tracing_subscriber::EnvFilter::try_new(&cli.log)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use std::io::IsTerminal;
    let (writer, guard, ansi) = match &cli.log_file {
        Some(path) => {
            let file = logfile::RotatingFile::open(
                path,
                cli.log_max_mib.saturating_mul(1 << 20),
                cli.log_keep,
            )
            .with_context(|| format!("--log-file {}", path.display()))?;
            let (w, g) = tracing_appender::non_blocking(file);
            (w, g, false)
        }
        None => {
            let (w, g) = tracing_appender::non_blocking(std::io::stderr());
            (w, g, std::io::stderr().is_terminal())
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_ansi(ansi)
        .with_target(false)
        .init();
    Ok(guard)
}

async fn run_bridge(a: BridgeArgs) -> Result<()> {
    let fleet = Fleet::load(&a.fleet)?;
    fleet.check_files(&a.fleet)?;
    let (_, uav) = fleet
        .uav(a.uav)
        .with_context(|| format!("{}: no [[uav]] with id {}", a.fleet.display(), a.uav))?;
    let px4 = ConnectionSpec::parse(a.px4.as_deref().unwrap_or(&uav.px4))?;
    let swarm_bind = a.swarm_bind.clone().unwrap_or_else(|| uav.swarm.clone());
    let swarm_endpoints = if a.swarm_endpoints.is_empty() {
        fleet.swarm.endpoints.clone()
    } else {
        a.swarm_endpoints.clone()
    };
    let mut cfg = BridgeConfig::from_fleet(&fleet, a.uav)?;
    cfg.auto_launch = a.auto_launch;
    let opts = DaemonOptions {
        px4,
        swarm_bind,
        swarm_endpoints,
        exit_after_landing: a.exit_after_landing,
        swarm_key: swarm_key(&a.fleet, &fleet)?,
        swarm_state: a.swarm_state.clone(),
    };
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    let controller = a
        .controller
        .map(ControllerKind::from)
        .unwrap_or(fleet.policy.controller);
    let bridge = match controller {
        ControllerKind::Policy => {
            let dir = model_dir(&a.fleet, &fleet, a.model.as_deref());
            let policy = load_policy(&dir)?;
            // The policy acts once per training step: a control rate off it flies another policy.
            fleet
                .check_rate_against_policy(policy.metadata().physics.dt)
                .with_context(|| format!("{} against {}", a.fleet.display(), dir.display()))?;
            tracing::info!(uav = a.uav, "flying the learned policy {}", dir.display());
            Bridge::with_policy(cfg, policy)
        }
        ControllerKind::Fallback => {
            tracing::info!(uav = a.uav, "flying the deterministic fallback controller");
            Bridge::new(cfg)
        }
    };
    let summary = laei_bridge::daemon::run(bridge, opts, stop).await?;
    tracing::info!(uav = a.uav, "exiting in phase {}", summary.final_phase);
    if let Some(p) = a.summary {
        std::fs::write(&p, serde_json::to_vec_pretty(&summary)?)
            .with_context(|| format!("write {}", p.display()))?;
    }
    match summary.yielded_reason {
        Some(reason) => Err(BridgeYielded(reason).into()),
        None => Ok(()),
    }
}

/// The bridge ended its run having yielded control (PX4 failsafe, pilot, operator RTL): exit
/// status 3, so a supervisor script can tell it from a mission flown (0) and an error (1).
#[derive(Debug, thiserror::Error)]
#[error("the bridge yielded control to PX4 and did not take it back: {0}")]
struct BridgeYielded(String);

fn main() -> std::process::ExitCode {
    quiet_broken_pipe();
    let cli = Cli::parse();
    let _log_guard = match init_logging(&cli) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e:#}");
            return std::process::ExitCode::FAILURE;
        }
    };
    launch::exit_with_parent();
    // The bridge is one select loop: on one thread it has no cross-thread wake-ups, which is
    // most of what a second worker would cost a companion computer per setpoint.
    let rt = match cli.cmd {
        Cmd::Bridge(_)
        | Cmd::Bench(bench::BenchArgs {
            cmd: Some(bench::BenchCmd::Floor(_)),
            ..
        }) => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build(),
        _ => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build(),
    };
    let rt = match rt {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let result = rt.block_on(async {
        match cli.cmd {
            Cmd::Bridge(a) => run_bridge(a).await,
            Cmd::MockPx4(a) => mock::run(a).await,
            Cmd::Demo(a) => demo::run(a).await,
            Cmd::Soak(a) => soak::run(a).await,
            Cmd::Bench(a) => bench::run(a).await,
            Cmd::Eval(a) => eval::run(a),
            Cmd::Scale(a) => scale::run(a).await,
            Cmd::PolicyServe(a) => policy_serve::run(a).await,
            Cmd::Mothership(a) => mothership_cmd::run(a).await,
            Cmd::Fleet(a) => fleet_cmd::run(a).await,
            Cmd::Keygen(a) => mothership_cmd::keygen(a),
            Cmd::Impair(a) => impair_cmd::proxy(a).await,
            Cmd::Relay { bind, impair } => {
                let params = impair.params()?;
                let sock = tokio::net::UdpSocket::bind(&bind)
                    .await
                    .with_context(|| format!("bind {bind}"))?;
                tracing::info!("swarm relay on {}", sock.local_addr()?);
                tokio::select! {
                    _ = impair_cmd::relay(sock, params, None, Default::default(), None) => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
                Ok(())
            }
            Cmd::Table1 { cases, seed } => {
                let md = laei_mothership::report::table1_markdown(cases, seed)?;
                println!("{md}");
                Ok(())
            }
        }
    });
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<BridgeYielded>().is_some() => {
            eprintln!("{e:#}");
            std::process::ExitCode::from(3)
        }
        // Already printed as JSON on stdout (`laei fleet … --json`).
        Err(e) if e.downcast_ref::<fleet_cmd::ReportedAsJson>().is_some() => {
            std::process::ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

//! `laei`: the vehicle and ground product — the companion bridge, the mothership, the operator's
//! console, key generation, the policy server — and, with the `lab` feature (on by default), the
//! lab's subcommands from `laei-lab` (demo, mock PX4, eval, soak, scale, bench, relay, impair).
//! A companion computer's build leaves the lab out: `cargo build --profile deploy
//! --no-default-features`.

mod fleet_cmd;
mod logfile;
mod mothership_cmd;
mod policy_serve;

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
    about = "LAEI UAV swarm: companion bridge, mothership, operator console (and, in a lab build, the mock PX4, the loopback demo and the evaluation)"
)]
struct Cli {
    /// Log filter: a level, and TARGET=LEVEL pairs, comma-separated, e.g. `info`,
    /// `warn,laei_bridge=debug`.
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
    /// The policy on the companion computer: answers observations with actions over UDP.
    PolicyServe(policy_serve::PolicyServeArgs),
    /// The supervisor: failure detection, recovery, reassignment, η guidance; primary or backup.
    Mothership(mothership_cmd::MothershipArgs),
    /// The operator's console: status, watch, assign, fail, params, goals, start, hold, land, rtl.
    Fleet(fleet_cmd::FleetArgs),
    /// Write a new swarm-link signing key.
    Keygen(mothership_cmd::KeygenArgs),
    #[cfg(feature = "lab")]
    #[command(flatten)]
    Lab(laei_lab::LabCmd),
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
    /// Append each minute's loop figures (setpoint latency quantiles, setpoints, PX4 frames,
    /// refused swarm messages) to this file as one JSON line, as the `loop stats` log line says.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// Which controller flies: the learned `policy` or the deterministic `fallback`
    /// (default: the fleet file's [policy] controller).
    #[arg(long, value_name = "policy|fallback")]
    controller: Option<ControllerKind>,
    /// The model directory (policy.onnx + metadata.json), overriding the fleet file's.
    #[arg(long)]
    model: Option<PathBuf>,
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
    use std::io::IsTerminal;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    // Targets and levels only (no span or field filters): no regex engine in a vehicle's binary.
    let filter: tracing_subscriber::filter::Targets = cli.log.parse().with_context(|| {
        format!(
            "--log {:?}: expected a level and TARGET=LEVEL pairs, comma-separated (e.g. \
             warn,laei_bridge=debug)",
            cli.log
        )
    })?;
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
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(writer)
                .with_ansi(ansi)
                .with_target(false),
        )
        .with(filter)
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
    // One machine-readable line for whoever started us, as `laei mock-px4` and `laei mothership`
    // print theirs: where the sockets are.
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::unbounded_channel();
    tokio::spawn(async move {
        if let Some(r) = ready_rx.recv().await
            && let Ok(line) = serde_json::to_string(&r)
        {
            // Never a panic on a closed stdout (a flight process does not die of its log).
            use std::io::Write;
            let _ = writeln!(std::io::stdout().lock(), "READY {line}");
        }
    });
    let opts = DaemonOptions {
        px4,
        swarm_bind,
        swarm_endpoints,
        exit_after_landing: a.exit_after_landing,
        swarm_key: laei_proto::SigningKey::load_swarm_key(
            fleet.swarm_key_path(&a.fleet)?.as_deref(),
        )
        .with_context(|| format!("[swarm] key_file in {}", a.fleet.display()))?,
        swarm_state: a.swarm_state.clone(),
        ready: Some(ready_tx),
        stats: match &a.stats {
            Some(path) => Some(stats_writer(path).await?),
            None => None,
        },
    };
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    let controller = a.controller.unwrap_or(fleet.policy.controller);
    let bridge = match controller {
        ControllerKind::Policy => {
            let dir = fleet.model_dir(&a.fleet, a.model.as_deref());
            let policy = laei_policy::Policy::load_for_flight(&dir)?;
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

/// The `--stats` file's writer: a task of its own appends each line, so a slow disk never holds
/// up the setpoint loop (a line that cannot be written is logged and dropped).
async fn stats_writer(
    path: &Path,
) -> Result<tokio::sync::mpsc::UnboundedSender<laei_bridge::daemon::LoopStats>> {
    use tokio::io::AsyncWriteExt;
    let mut file = tokio::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .await
        .with_context(|| format!("--stats {}", path.display()))?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<laei_bridge::daemon::LoopStats>();
    let shown = path.display().to_string();
    tokio::spawn(async move {
        while let Some(s) = rx.recv().await {
            let Ok(mut line) = serde_json::to_vec(&s) else {
                continue;
            };
            line.push(b'\n');
            if let Err(e) = file.write_all(&line).await {
                tracing::warn!("--stats {shown}: {e}");
            }
        }
    });
    Ok(tx)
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
    #[cfg(feature = "lab")]
    laei_lab::launch::exit_with_parent();
    // The bridge is one select loop: on one thread it has no cross-thread wake-ups, which is
    // most of what a second worker would cost a companion computer per setpoint.
    let current_thread = match &cli.cmd {
        Cmd::Bridge(_) => true,
        #[cfg(feature = "lab")]
        Cmd::Lab(c) => c.wants_current_thread(),
        _ => false,
    };
    let rt = match current_thread {
        true => tokio::runtime::Builder::new_current_thread()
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
            Cmd::PolicyServe(a) => policy_serve::run(a).await,
            Cmd::Mothership(a) => mothership_cmd::run(a).await,
            Cmd::Fleet(a) => fleet_cmd::run(a).await,
            Cmd::Keygen(a) => mothership_cmd::keygen(a),
            #[cfg(feature = "lab")]
            Cmd::Lab(c) => laei_lab::run(c).await,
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

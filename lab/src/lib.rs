//! The laei lab: everything that flies the product in a test world rather than on a vehicle.
//!
//! The mock PX4 world (`laei mock-px4`), the loopback demo and its chaos runs, the soak, the
//! scale runs, the benchmarks, the evaluation (paper Tables 1 and 2, figures), the swarm relay
//! and the link impairer, and the launcher that starts the product's processes as children of a
//! harness. None of it is linked into the vehicle build: the `laei` binary carries these
//! subcommands only with its `lab` feature (on by default; `--no-default-features` for a
//! companion computer).
//!
//! The lab is an application, as the binary is: its commands report `anyhow` errors with context
//! to a person; the libraries it drives have typed errors.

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
mod impair;
mod impair_cmd;
pub mod launch;
mod mock_cmd;
mod plot;
mod procfs;
mod scale;
mod scale_fleet;
mod scale_plot;
mod scale_report;
mod soak;
mod soak_plot;
mod stats;

use anyhow::{Context, Result};

/// The lab's subcommands of `laei`.
#[derive(clap::Subcommand, Debug)]
pub enum LabCmd {
    /// A drop-in for PX4 SITL: N simulated multicopters in one world, on PX4 SITL's ports.
    MockPx4(mock_cmd::MockArgs),
    /// Fly the whole mission of fleet.toml on loopback: the mock world, one bridge per UAV.
    Demo(demo::DemoArgs),
    /// Fly for a long time with repeated missions, recording each process's CPU and RSS, the
    /// bridges' loop latency and the drops per minute; plot them; judge RSS growth.
    Soak(soak::SoakArgs),
    /// Paper Table 2: GWO, A*, IG-A*, ORCA, PPO and LAEI on the canonical scenario and random
    /// ones (mean and 95 % interval), a lost-UAV case, figures; optionally the policy on a remote
    /// edge device, and the transfer check through the real processes.
    Eval(eval::EvalArgs),
    /// Measure the bridge loop, setpoint jitter, CPU and memory, and the mock's real-time factor.
    Bench(bench::BenchArgs),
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

impl LabCmd {
    /// Whether the command runs on a single-threaded runtime (the bridge loop's floor bench
    /// measures what one thread costs, as the bridge runs).
    pub fn wants_current_thread(&self) -> bool {
        matches!(
            self,
            LabCmd::Bench(bench::BenchArgs {
                cmd: Some(bench::BenchCmd::Floor(_)),
                ..
            })
        )
    }
}

/// Runs a lab command.
pub async fn run(cmd: LabCmd) -> Result<()> {
    match cmd {
        LabCmd::MockPx4(a) => mock_cmd::run(a).await,
        LabCmd::Demo(a) => demo::run(a).await,
        LabCmd::Soak(a) => soak::run(a).await,
        LabCmd::Bench(a) => bench::run(a).await,
        LabCmd::Eval(a) => eval::run(a),
        LabCmd::Scale(a) => scale::run(a).await,
        LabCmd::Impair(a) => impair_cmd::proxy(a).await,
        LabCmd::Relay { bind, impair } => {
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
        LabCmd::Table1 { cases, seed } => {
            let md = laei_mothership::report::table1_markdown(cases, seed)?;
            println!("{md}");
            Ok(())
        }
    }
}

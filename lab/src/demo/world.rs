//! Starting a demo's world: the mock PX4 world, the swarm relay, the primary and backup
//! motherships and one bridge per UAV, then the operator's launch.

use super::{DemoArgs, Setup, write_ready};
use anyhow::{Context, Result};
use laei_config::Fleet;
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::process::Child;

/// The run's processes and sockets: the mock world, the relay, the motherships (unless
/// `--no-mothership`) and one bridge per UAV. Fields drop in the reverse order of their start.
pub(super) struct World {
    pub(super) bridges_ready: crate::launch::ReadyBridges,
    pub(super) bridges: Vec<(u32, Child)>,
    pub(super) supervisors: Option<crate::demo_supervisors::Supervisors>,
    pub(super) relay: Relay,
    pub(super) ready: laei_mock_px4::Ready,
    pub(super) mock: Child,
}

impl World {
    /// Starts the mock, the relay, the motherships and the bridges; then, with motherships, the
    /// operator's launch.
    pub(super) async fn start(a: &DemoArgs, s: &Setup) -> Result<Self> {
        let (mock, ready) = start_mock(a, s).await?;
        let relay = Relay::start(a, s).await?;
        let supervisors = if a.no_mothership {
            None
        } else {
            Some(start_supervisors(&a.out, &s.exe, &s.fleet_path, relay.addr).await?)
        };

        let mut bridges = crate::launch::Bridges {
            fleet: &s.fleet_path,
            relay: relay.addr,
            controller: s.controller,
            model: &s.model,
            out: &a.out,
            exit_after_landing: true,
            // Without a supervisor nobody could launch them.
            auto_launch: supervisors.is_none(),
        }
        .spawn(&s.exe, &ready)?;
        let bridges_ready = crate::launch::watch_ready(&mut bridges);
        // The operator's part: every UAV go, then one launch through the leading mothership's
        // admin API, exactly as `laei fleet launch` sends it.
        if let Some(admin) = supervisors.as_ref().and_then(|s| s.admin()) {
            launch_as_operator(&a.fleet, &s.fleet, admin, s.started).await?;
        }
        Ok(Self {
            bridges_ready,
            bridges,
            supervisors,
            relay,
            ready,
            mock,
        })
    }
}

/// The mock world, on free ports so the demo never collides with a running PX4 SITL; the
/// vehicles' GCS links as PX4 SITL has them (18570 + i → 14550) so QGroundControl sees the
/// swarm (a taken port falls back to a free one). With `--kill-uav` and `--cut-px4`, the mock
/// injects them.
async fn start_mock(a: &DemoArgs, s: &Setup) -> Result<(Child, laei_mock_px4::Ready)> {
    let mut mock_cmd =
        crate::launch::mock_command_gcs(&s.exe, &s.fleet_path, a.gcs_base, &a.gcs_remote);
    mock_cmd
        .arg("--tlog-dir")
        .arg(&a.out)
        .arg("--report")
        .arg(a.out.join("world.json"));
    if let (Some(id), Some(at)) = (a.kill_uav, a.at) {
        s.fleet
            .uav(id)
            .with_context(|| format!("--kill-uav {id}: no such UAV in the fleet"))?;
        mock_cmd.arg("--kill").arg(format!("{id}@{at}"));
    }
    if let Some(cut) = &s.px4_cut {
        mock_cmd
            .arg("--cut")
            .arg(crate::demo_chaos::ChaosArgs::mock_cut_arg(cut));
    }
    let (mock, ready) = crate::launch::start_mock(
        &mut mock_cmd,
        &a.out.join("mock-px4.log"),
        Duration::from_secs(20),
    )
    .await?;
    let gcs_ports: Vec<String> = ready
        .vehicles
        .iter()
        .map(|v| format!("{}:{}", v.sysid, v.gcs.port()))
        .collect();
    match ready.vehicles.first().and_then(|v| v.gcs_remote) {
        Some(to) => eprintln!(
            "GCS links (sysid:port) {}, streaming to {to}: QGroundControl on UDP {} sees the swarm",
            gcs_ports.join(" "),
            to.port()
        ),
        None => eprintln!("GCS links (sysid:port) {}", gcs_ports.join(" ")),
    }
    Ok((mock, ready))
}

/// The swarm relay, a task of this process: where it listens, what it counted, and (with
/// `--kill-mothership`) the tap's log of what crossed it.
pub(super) struct Relay {
    pub(super) addr: SocketAddr,
    pub(super) stats: crate::impair_cmd::SharedStats,
    pub(super) wire_log: crate::demo_journal::SharedWireLog,
}

impl Relay {
    /// Binds the relay on loopback and starts it, impaired as asked (`--swarm-cut-supervisors`:
    /// the cut only for the motherships), with the tap for `--kill-mothership`.
    async fn start(a: &DemoArgs, s: &Setup) -> Result<Self> {
        let relay_sock = UdpSocket::bind("127.0.0.1:0")
            .await
            .context("swarm relay")?;
        let relay_addr = relay_sock.local_addr()?;
        let relay_stats = crate::impair_cmd::SharedStats::default();
        let cut_only = a.impair.swarm_cut_supervisors.then(|| {
            vec![
                s.fleet.mothership.primary_sysid,
                s.fleet.mothership.backup_sysid,
            ]
        });
        let wire_log = crate::demo_journal::SharedWireLog::default();
        let tap = if a.kill_mothership {
            let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
            let key = laei_proto::SigningKey::load_swarm_key(
                s.fleet.swarm_key_path(&s.fleet_path)?.as_deref(),
            )?;
            tokio::spawn(crate::demo_journal::tap(rx, key, wire_log.clone()));
            Some(tx)
        } else {
            None
        };
        tokio::spawn(crate::impair_cmd::relay(
            relay_sock,
            s.impair,
            cut_only,
            relay_stats.clone(),
            tap,
        ));
        Ok(Self {
            addr: relay_addr,
            stats: relay_stats,
            wire_log,
        })
    }
}

/// The primary and backup motherships, announced to the person (the console command, the fleet
/// map) and in `OUT/ready.json` to scripts.
async fn start_supervisors(
    out: &Path,
    exe: &Path,
    fleet_path: &Path,
    relay: SocketAddr,
) -> Result<crate::demo_supervisors::Supervisors> {
    let s = crate::demo_supervisors::Supervisors::start(exe, fleet_path, out, &relay.to_string())
        .await?;
    let admins: Vec<String> = s.admins().iter().map(|a| format!("--admin {a}")).collect();
    if !admins.is_empty() {
        eprintln!(
            "motherships up: `laei fleet status {}` shows the swarm (`watch` follows a failover)",
            admins.join(" ")
        );
    }
    let map = match s.admins().as_slice() {
        [primary, backup, ..] => Some(format!("http://{primary}/?peer={backup}")),
        _ => None,
    };
    if let Some(url) = &map {
        eprintln!("fleet map: {url}");
    }
    write_ready(out, &s.admins(), map.as_deref())?;
    Ok(s)
}

/// The operator's part: every UAV go, then one launch through the leading mothership's admin
/// API, exactly as `laei fleet launch` sends it.
async fn launch_as_operator(
    fleet_path: &Path,
    fleet: &Fleet,
    admin: String,
    started: Instant,
) -> Result<()> {
    let client = laei_fleet::Client::new(admin, fleet.admin_token(fleet_path)?);
    let waited = laei_fleet::launch_when_go(&client, fleet.uavs.len(), Duration::from_secs(60))
        .await
        .context("the demo's launch")?;
    eprintln!(
        "[{:5.1} s] all {} UAVs go after {waited:.1} s: launched (`laei fleet launch`)",
        started.elapsed().as_secs_f64(),
        fleet.uavs.len()
    );
    Ok(())
}

//! Starting the loopback swarm's processes — the mock PX4 world, the bridges, the motherships —
//! as children of a harness command (`laei demo`, `laei soak`, `laei bench`, `laei bench peer`):
//! one place for their command lines and logs, and for tying their lives to the harness's.
//!
//! A child started here gets a pipe on its stdin that only the harness holds, and
//! [`EXIT_WITH_PARENT`] in its environment; [`exit_with_parent`] (called first thing by every
//! `laei` process) then exits the child when that pipe reaches end-of-file. The kernel closes
//! the pipe however the harness ends — including `kill -9`, where `kill_on_drop` never runs — so
//! no mock, bridge or mothership is left flying on its own. A process started by hand (a bridge
//! beside a real PX4) has no such variable and ignores its stdin.

use anyhow::{Context, Result};
use laei_config::ControllerKind;
use std::io::Read;
use std::net::SocketAddr;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

/// The environment variable that tells a child its harness holds its stdin.
pub const EXIT_WITH_PARENT: &str = "LAEI_EXIT_WITH_PARENT";

/// Exit status of a child whose harness went away.
const PARENT_GONE: i32 = 70;

/// In a child started by [`spawn_logged`]: exit as soon as the harness is gone (stdin at EOF).
/// Does nothing in a process started any other way.
pub fn exit_with_parent() {
    if std::env::var_os(EXIT_WITH_PARENT).is_none() {
        return;
    }
    let spawned = std::thread::Builder::new()
        .name("parent-watch".into())
        .spawn(|| {
            let mut stdin = std::io::stdin().lock();
            let mut buf = [0u8; 64];
            // Anything written is ignored; only the end of the pipe matters.
            while matches!(stdin.read(&mut buf), Ok(n) if n > 0) {}
            tracing::warn!("the process that started this one is gone; exiting");
            std::process::exit(PARENT_GONE);
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot watch for the parent's exit: {e}");
    }
}

/// Spawns `cmd` with stderr to `log`, its stdin tied to this process (see the module docs), and
/// killed when the returned [`Child`] is dropped.
pub fn spawn_logged(cmd: &mut Command, log: &Path) -> Result<Child> {
    let file = std::fs::File::create(log).with_context(|| format!("create {}", log.display()))?;
    cmd.stderr(Stdio::from(file));
    spawn_tied(cmd)
}

/// Spawns `cmd` (whose stdout and stderr the caller has set) tied to this process.
pub fn spawn_tied(cmd: &mut Command) -> Result<Child> {
    cmd.stdin(Stdio::piped())
        .env(EXIT_WITH_PARENT, "1")
        .kill_on_drop(true);
    let mut child = cmd.spawn().context("spawn")?;
    hold_stdin(&mut child)?;
    Ok(child)
}

/// Takes the child's stdin pipe out of the `Child` and holds it until this process ends.
///
/// tokio closes a child's stdin when it is waited for, which would end a child asked to stop
/// cleanly (and still writing its summary) at once. Held here, the pipe closes when this process
/// ends, however it ends; it is close-on-exec, so no other child inherits it.
pub fn hold_stdin(child: &mut Child) -> Result<()> {
    if let Some(stdin) = child.stdin.take() {
        let fd = stdin.into_owned_fd().context("child stdin")?;
        HELD.lock().unwrap_or_else(|e| e.into_inner()).push(fd);
    }
    Ok(())
}

/// The write ends of the children's stdin pipes (see [`spawn_tied`]).
static HELD: std::sync::Mutex<Vec<std::os::fd::OwnedFd>> = std::sync::Mutex::new(Vec::new());

/// Reads the child's stdout up to its `READY {json}` line and parses the JSON.
pub async fn read_ready<T: serde::de::DeserializeOwned>(
    child: &mut Child,
    within: Duration,
) -> Result<T> {
    let stdout = child.stdout.take().context("stdout is not piped")?;
    let mut lines = BufReader::new(stdout).lines();
    loop {
        let line = tokio::time::timeout(within, lines.next_line())
            .await
            .context("no READY line in time")??
            .context("exited before it was ready")?;
        if let Some(json) = line.strip_prefix("READY ") {
            return serde_json::from_str(json).context("READY line");
        }
    }
}

/// `laei mock-px4` for the fleet file on free ports (vehicles, remote side, GCS links and
/// control socket; the GCS links stream to no fixed port), its READY line on stdout. Callers add
/// fault flags and outputs.
pub fn mock_command(exe: &Path, fleet: &Path) -> Command {
    mock_command_gcs(exe, fleet, 0, "none")
}

/// [`mock_command`] with the vehicles' GCS links on `gcs_base + i` (0: free ports), streaming to
/// `gcs_remote` (`HOST:PORT`, `none`: only to ground stations that talk to them).
pub fn mock_command_gcs(exe: &Path, fleet: &Path, gcs_base: u16, gcs_remote: &str) -> Command {
    let mut cmd = Command::new(exe);
    cmd.args(["mock-px4", "--fleet"])
        .arg(fleet)
        .args(["--listen-base", "0", "--remote-base", "0"])
        .arg("--gcs-base")
        .arg(gcs_base.to_string())
        .arg("--gcs-remote")
        .arg(gcs_remote)
        .args(["--control", "127.0.0.1:0"])
        .stdout(Stdio::piped());
    cmd
}

/// Starts the mock and waits for its READY line.
pub async fn start_mock(
    cmd: &mut Command,
    log: &Path,
    within: Duration,
) -> Result<(Child, laei_mock_px4::Ready)> {
    let mut mock = spawn_logged(cmd, log)?;
    let ready = read_ready(&mut mock, within)
        .await
        .with_context(|| format!("mock-px4 did not get ready (see {})", log.display()))?;
    Ok((mock, ready))
}

/// The `laei bridge` processes of a loopback swarm: one per vehicle of the mock, each with its log
/// at `out/bridge-ID.log` and its summary at `out/bridge-ID.json`.
#[derive(Debug, Clone)]
pub struct Bridges<'a> {
    pub fleet: &'a Path,
    /// Where their swarm datagrams go (the harness's relay).
    pub relay: SocketAddr,
    pub controller: ControllerKind,
    pub model: &'a Path,
    pub out: &'a Path,
    pub exit_after_landing: bool,
    /// Bridges launch themselves (`--auto-launch`): no supervisor launches them.
    pub auto_launch: bool,
}

impl Bridges<'_> {
    /// The command line of the bridge of `uav`, whose PX4 (the mock vehicle) listens at `px4`.
    pub fn command(&self, exe: &Path, uav: u32, px4: SocketAddr) -> Command {
        let mut cmd = Command::new(exe);
        cmd.arg("bridge")
            .arg("--fleet")
            .arg(self.fleet)
            .args(["--uav", &uav.to_string()])
            .args(["--px4", &format!("udpout:{px4}")])
            .args(["--swarm-bind", "127.0.0.1:0"])
            .args(["--swarm-endpoint", &self.relay.to_string()])
            .arg("--summary")
            .arg(self.out.join(format!("bridge-{uav}.json")))
            .arg("--stats")
            .arg(self.out.join(format!("bridge-{uav}.stats.jsonl")))
            .args(["--controller", &self.controller.to_string()])
            .arg("--model")
            .arg(self.model)
            // Its READY line (where its sockets are), for [`watch_ready`].
            .stdout(Stdio::piped());
        if self.exit_after_landing {
            cmd.arg("--exit-after-landing");
        }
        if self.auto_launch {
            cmd.arg("--auto-launch");
        }
        cmd
    }

    /// Starts one bridge per vehicle the mock reported ready.
    pub fn spawn(&self, exe: &Path, ready: &laei_mock_px4::Ready) -> Result<Vec<(u32, Child)>> {
        ready
            .vehicles
            .iter()
            .map(|v| {
                let log = self.out.join(format!("bridge-{}.log", v.id));
                let child = spawn_logged(&mut self.command(exe, v.id, v.listen), &log)
                    .with_context(|| format!("bridge {}", v.id))?;
                Ok((v.id, child))
            })
            .collect()
    }
}

/// Each bridge's READY report, by UAV id, as the bridges print them.
pub type ReadyBridges = std::sync::Arc<
    std::sync::Mutex<std::collections::BTreeMap<u32, laei_bridge::daemon::BridgeReady>>,
>;

/// Reads the READY line of every bridge [`Bridges::spawn`] started (from its stdout, which it
/// takes) into the returned map as each arrives.
pub fn watch_ready(bridges: &mut [(u32, Child)]) -> ReadyBridges {
    let ready = ReadyBridges::default();
    for (id, child) in bridges.iter_mut() {
        let Some(stdout) = child.stdout.take() else {
            continue;
        };
        let (id, ready) = (*id, ready.clone());
        tokio::spawn(async move {
            let mut lines = BufReader::new(stdout).lines();
            while let Ok(Some(line)) = lines.next_line().await {
                let Some(json) = line.strip_prefix("READY ") else {
                    continue;
                };
                match serde_json::from_str(json) {
                    Ok(r) => {
                        if let Ok(mut m) = ready.lock() {
                            m.insert(id, r);
                        }
                    }
                    Err(e) => tracing::warn!("bridge {id}'s READY line: {e}"),
                }
            }
        });
    }
    ready
}

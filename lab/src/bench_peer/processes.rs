//! `laei bench peer`'s processes: the mock world, the bridge, the machine's floor and the MAVSDK
//! sides, each side in a process group of its own; started, watched until every vehicle is armed
//! in OFFBOARD, and stopped.

use super::{PeerArgs, Tracker, children, in_offboard, proc_name};
use anyhow::{Context, Result, bail};
use laei_config::Fleet;
use laei_transforms::VmasVel;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};
use tokio::process::{Child, Command};

/// One MAVSDK side: its Python, what it runs, its vehicle.
#[derive(Debug)]
pub(super) struct Peer {
    pub(super) uav: u32,
    /// Its UAV's place in the fleet.
    pub(super) index: usize,
    python: PathBuf,
    pub(super) mavsdk: String,
    pub(super) python_version: String,
    group: Option<Group>,
    servers: Vec<u32>,
}

impl Peer {
    /// One side per `--python`, flying UAV 2, 3, … of the fleet, with the MAVSDK and Python
    /// versions its Python reports.
    pub(super) async fn all(a: &PeerArgs, fleet: &Fleet) -> Vec<Peer> {
        let mut peers = Vec::new();
        for (k, python) in a.python.iter().enumerate() {
            let (mavsdk, python_version) = python_versions(python).await;
            peers.push(Peer {
                uav: fleet.uavs[k + 1].id,
                index: k + 1,
                python: python.clone(),
                mavsdk,
                python_version,
                group: None,
                servers: Vec::new(),
            });
        }
        peers
    }
}

/// The processes of one run but the MAVSDK sides (those are in their [`Peer`]s): the mock world,
/// the bridge (UAV 1) and the floor. Fields drop in the reverse order of their start.
#[derive(Debug)]
pub(super) struct Running {
    floor: Group,
    bridge: Group,
    bridge_pid: u32,
    pub(super) ready: laei_mock_px4::Ready,
    mock: Child,
}

impl Running {
    /// Starts the mock world, then the bridge, the floor and each side's MAVSDK script.
    pub(super) async fn start(
        a: &PeerArgs,
        exe: &Path,
        fleet: &Fleet,
        peers: &mut [Peer],
    ) -> Result<Self> {
        let bridge_uav = &fleet.uavs[0];
        let rate = fleet.control.setpoint_rate_hz;
        let mut mock_cmd = Command::new(exe);
        mock_cmd
            .args(["--log", "warn", "mock-px4", "--listen-base", "0"])
            .args(["--remote-base", "0", "--fleet"])
            .arg(&a.fleet)
            .arg("--tlog-dir")
            .arg(&a.out)
            .stdout(Stdio::piped());
        let mut mock = crate::launch::spawn_logged(&mut mock_cmd, &a.out.join("mock-px4.log"))?;
        let ready: laei_mock_px4::Ready =
            crate::launch::read_ready(&mut mock, Duration::from_secs(30)).await?;

        let bridge = Group::spawn(
            Command::new(exe)
                .args(["--log", "warn", "bridge", "--uav"])
                .arg(bridge_uav.id.to_string())
                .arg("--fleet")
                .arg(&a.fleet)
                .args([
                    "--px4",
                    &format!("udpout:{}", listen(&ready, bridge_uav.id)?),
                ])
                .args(["--swarm-bind", "127.0.0.1:0", "--auto-launch"])
                .stdout(std::process::Stdio::null()),
            &a.out.join("bridge.log"),
        )?;
        // The machine's floor: the bridge's runtime and clock at the same rate, with nothing to do.
        let floor = Group::spawn(
            Command::new(exe)
                .args(["--log", "warn", "bench", "floor", "--hz"])
                .arg(rate.to_string()),
            &a.out.join("floor.log"),
        )?;
        start_scripts(a, fleet, &ready, peers)?;
        let bridge_pid = bridge.pid().context("bridge pid")?;
        Ok(Self {
            floor,
            bridge,
            bridge_pid,
            ready,
            mock,
        })
    }

    /// Waits until every vehicle is armed in OFFBOARD (an error if a side exits first, or at
    /// `--ready-timeout`); returns the seconds it took.
    pub(super) async fn wait_for_offboard(
        &mut self,
        a: &PeerArgs,
        fleet: &Fleet,
        peers: &mut [Peer],
    ) -> Result<f64> {
        let t_ready = Instant::now();
        loop {
            if let Ok(Some(s)) = self.bridge.child.try_wait() {
                bail!("the bridge exited with {s} (see bridge.log)");
            }
            for p in peers.iter_mut() {
                if let Some(g) = &mut p.group
                    && let Ok(Some(s)) = g.child.try_wait()
                {
                    bail!(
                        "the MAVSDK script of UAV {} exited with {s} (see mavsdk-{}.log)",
                        p.uav,
                        p.uav
                    );
                }
            }
            let st =
                crate::demo::control(self.ready.control, &serde_json::json!({"cmd": "status"}))
                    .await?;
            if fleet.uavs.iter().all(|u| in_offboard(&st, u.id)) {
                break;
            }
            if t_ready.elapsed().as_secs_f64() > a.ready_timeout {
                bail!(
                    "not every vehicle was armed in OFFBOARD within {} s: {st}",
                    a.ready_timeout
                );
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        Ok(t_ready.elapsed().as_secs_f64())
    }

    /// The /proc trackers of each side: the bridge, the floor, then each MAVSDK side's script
    /// and its `mavsdk_server` children (an error if a gRPC MAVSDK has none).
    pub(super) fn trackers(&self, peers: &mut [Peer]) -> Result<Vec<Vec<Tracker>>> {
        let floor_pid = self.floor.pid().context("floor pid")?;
        let mut trackers = vec![
            vec![Tracker::new("laei bridge", self.bridge_pid)],
            vec![Tracker::new("laei bench floor", floor_pid)],
        ];
        for p in peers.iter_mut() {
            let pid = p
                .group
                .as_ref()
                .and_then(Group::pid)
                .context("script pid")?;
            p.servers = children(pid);
            let native = p.mavsdk.starts_with(|c: char| c >= '4');
            anyhow::ensure!(
                native || !p.servers.is_empty(),
                "the MAVSDK {} script (pid {pid}) has no mavsdk_server child",
                p.mavsdk
            );
            let mut t = vec![Tracker::new("python (MAVSDK script)", pid)];
            t.extend(p.servers.iter().map(|s| Tracker::new(&proc_name(*s), *s)));
            trackers.push(t);
        }
        Ok(trackers)
    }

    /// Shuts the mock down, then stops the bridge, the floor and each MAVSDK side.
    pub(super) async fn stop(&mut self, peers: &mut [Peer]) {
        let _ =
            crate::demo::control(self.ready.control, &serde_json::json!({"cmd": "shutdown"})).await;
        let _ = tokio::time::timeout(Duration::from_secs(5), self.mock.wait()).await;
        self.bridge.stop(Duration::from_secs(3)).await;
        self.floor.stop(Duration::from_secs(3)).await;
        for p in peers.iter_mut() {
            if let Some(g) = &mut p.group {
                g.stop(Duration::from_secs(3)).await;
            }
        }
    }
}

/// Starts each side's MAVSDK script on its vehicle, flying to its goal at the fleet's speed.
fn start_scripts(
    a: &PeerArgs,
    fleet: &Fleet,
    ready: &laei_mock_px4::Ready,
    peers: &mut [Peer],
) -> Result<()> {
    let rate = fleet.control.setpoint_rate_hz;
    // The script lands when its own --duration is up; the window ends well before.
    let script_s = a.ready_timeout + a.seconds + 30.0;
    for p in peers.iter_mut() {
        let uav = &fleet.uavs[p.index];
        let tf = fleet.transform_for(p.index)?;
        let goal = tf.to_ned(uav.goal());
        let v_max = tf
            .vel_to_ned(VmasVel::new(fleet.guidance.v_max, 0.0))
            .horizontal_speed();
        p.group = Some(Group::spawn(
            Command::new(&p.python)
                .arg("-u")
                .arg(&a.script)
                .args(["--connect", &format!("udpout://{}", listen(ready, uav.id)?)])
                .args(["--rate", &rate.to_string()])
                .args(["--goal-north", &goal.north.to_string()])
                .args(["--goal-east", &goal.east.to_string()])
                .args(["--alt", &(-goal.down).to_string()])
                .args(["--v-max", &v_max.to_string()])
                .args(["--climb-mps", &fleet.control.climb_mps.to_string()])
                .args(["--prime-s", &fleet.control.prime_s.to_string()])
                .args(["--duration", &script_s.to_string()]),
            &a.out.join(format!("mavsdk-{}.log", uav.id)),
        )?);
    }
    Ok(())
}

/// Where the mock's vehicle `id` listens.
fn listen(ready: &laei_mock_px4::Ready, id: u32) -> Result<SocketAddr> {
    ready
        .vehicles
        .iter()
        .find(|v| v.id == id)
        .map(|v| v.listen)
        .with_context(|| format!("mock has no vehicle {id}"))
}

/// Kills a child's whole process group on drop (the MAVSDK script's `mavsdk_server` with it).
#[derive(Debug)]
pub(super) struct Group {
    pub(super) child: Child,
    pgid: Option<u32>,
}

impl Group {
    pub(super) fn spawn(cmd: &mut Command, log: &Path) -> Result<Self> {
        let file =
            std::fs::File::create(log).with_context(|| format!("create {}", log.display()))?;
        let err = file.try_clone()?;
        cmd.stdout(Stdio::from(file))
            .stderr(Stdio::from(err))
            // A laei child exits with this process (src/launch.rs); a script ignores the pipe.
            .stdin(Stdio::piped())
            .env(crate::launch::EXIT_WITH_PARENT, "1")
            .process_group(0)
            .kill_on_drop(true);
        let mut child = cmd.spawn().context("spawn")?;
        crate::launch::hold_stdin(&mut child)?;
        let pgid = child.id();
        Ok(Self { child, pgid })
    }

    pub(super) fn pid(&self) -> Option<u32> {
        self.pgid
    }

    fn signal(&self, sig: &str) {
        if let Some(g) = self.pgid {
            let _ = std::process::Command::new("kill")
                .args([sig, "--", &format!("-{g}")])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
    }

    /// SIGTERM to the group, then SIGKILL after `grace`.
    pub(super) async fn stop(&mut self, grace: Duration) {
        self.signal("-TERM");
        if tokio::time::timeout(grace, self.child.wait())
            .await
            .is_err()
        {
            self.signal("-KILL");
            let _ = self.child.wait().await;
        }
        // Whatever of the group outlived its leader.
        self.signal("-KILL");
        self.pgid = None;
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        self.signal("-KILL");
    }
}

/// The MAVSDK-Python and Python versions of `python` (`?` where it cannot tell).
async fn python_versions(python: &Path) -> (String, String) {
    let out = Command::new(python)
        .args([
            "-c",
            "import importlib.metadata as m, platform; print(m.version('mavsdk'), platform.python_version())",
        ])
        .output()
        .await;
    match out {
        Ok(o) if o.status.success() => {
            let s = String::from_utf8_lossy(&o.stdout);
            let mut it = s.split_whitespace();
            (
                it.next().unwrap_or("?").to_string(),
                it.next().unwrap_or("?").to_string(),
            )
        }
        _ => ("?".into(), "?".into()),
    }
}

//! The mock against real PX4 on the same command line: `laei bridge --fleet fleet.toml --uav 1
//! --auto-launch --exit-after-landing` flies `laei mock-px4 --vehicles 1` (recording a tlog), and
//! the mission's timeline in that tlog is compared with the one in
//! `tests/fixtures/px4-sitl/bridge-mission-real-px4.tlog`, the same bridge flying PX4 SITL (SIH):
//! the mode sequence must match and each duration (ARM → first rise, ARM → 1/2/3/4 m up,
//! ARM → goal reached, NAV_LAND → on the ground, NAV_LAND → disarmed) be within 15 % of PX4's.
//!
//! No Python: the tlogs are read with `laei_link::tlog`. The figures are printed as a table
//! (`cargo test --test mock_vs_px4 -- --nocapture`); docs/px4-sitl-observed.md § 9 quotes them.

use laei_link::MavMessage;
use mavlink::dialects::common::{MavCmd, MavLandedState, MavModeFlag, MavResult};
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How close the mock's durations must be to PX4's.
const TOLERANCE: f64 = 0.15;
/// "Goal reached": the first time the horizontal position is this close to the final hover point
/// (where the vehicle was when it was told to land).
const GOAL_RADIUS_M: f32 = 0.5;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// PX4's mode as its heartbeat shows it: `custom_mode` and the armed flag.
type Mode = (u32, bool);

fn mode_name((custom, armed): Mode) -> String {
    let main = (custom >> 16) & 0xff;
    let sub = custom >> 24;
    let name = match (main, sub) {
        (1, _) => "MANUAL",
        (2, _) => "ALTCTL",
        (3, _) => "POSCTL",
        (4, 2) => "AUTO.TAKEOFF",
        (4, 3) => "AUTO.LOITER",
        (4, 4) => "AUTO.MISSION",
        (4, 5) => "AUTO.RTL",
        (4, 6) => "AUTO.LAND",
        (6, _) => "OFFBOARD",
        _ => "?",
    };
    format!("{name} {}", if armed { "armed" } else { "disarmed" })
}

/// One mission's timeline, seconds from the accepted ARM (the land figures from the accepted
/// NAV_LAND).
#[derive(Debug, Default)]
struct Timeline {
    modes: Vec<Mode>,
    rise: f64,
    up: [f64; 4],
    goal: f64,
    on_ground: f64,
    disarmed: f64,
}

impl Timeline {
    fn rows(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("ARM -> first rise", self.rise),
            ("ARM -> 1 m up", self.up[0]),
            ("ARM -> 2 m up", self.up[1]),
            ("ARM -> 3 m up", self.up[2]),
            ("ARM -> 4 m up", self.up[3]),
            ("ARM -> goal reached", self.goal),
            ("NAV_LAND -> ON_GROUND", self.on_ground),
            ("NAV_LAND -> disarmed", self.disarmed),
        ]
    }
}

/// The timeline of the tlog at `path`: PX4 is component 1 of the first system that sends a
/// PX4 heartbeat from component 1.
fn timeline(path: &Path) -> Timeline {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (frames, stats) = laei_link::tlog::read_tlog(&bytes);
    assert_eq!(stats.crc_errors, 0, "{}", path.display());
    let px4_sys = frames
        .iter()
        .find(|(_, f)| f.header.component_id == 1 && matches!(f.msg, MavMessage::HEARTBEAT(_)))
        .map(|(_, f)| f.header.system_id)
        .expect("a PX4 heartbeat");
    let t0 = frames.first().map(|(t, _)| *t).expect("frames");
    let px4: Vec<(f64, &MavMessage)> = frames
        .iter()
        .filter(|(_, f)| (f.header.system_id, f.header.component_id) == (px4_sys, 1))
        .map(|(t, f)| ((t - t0) as f64 / 1e6, &f.msg))
        .collect();
    let ack = |cmd: MavCmd| {
        px4.iter()
            .find_map(|(t, m)| match m {
                MavMessage::COMMAND_ACK(a)
                    if a.command == cmd && a.result == MavResult::MAV_RESULT_ACCEPTED =>
                {
                    Some(*t)
                }
                _ => None,
            })
            .unwrap_or_else(|| panic!("{}: no accepted {cmd:?}", path.display()))
    };
    let arm = ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
    let land = ack(MavCmd::MAV_CMD_NAV_LAND);
    let positions: Vec<(f64, [f32; 4])> = px4
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some((*t, [p.x, p.y, p.z, p.vz])),
            _ => None,
        })
        .collect();
    let before = |at: f64| {
        positions
            .iter()
            .rev()
            .find(|(t, _)| *t <= at)
            .map(|(_, p)| *p)
            .expect("a position before")
    };
    let ground_z = before(arm)[2];
    let hover = before(land);
    let first_after = |from: f64, what: &str, cond: &dyn Fn(&[f32; 4]) -> bool| {
        positions
            .iter()
            .find(|(t, p)| *t >= from && cond(p))
            .map(|(t, _)| t - from)
            .unwrap_or_else(|| panic!("{}: never {what}", path.display()))
    };
    let rise = first_after(arm, "rose", &|p| p[3] < -0.1 || ground_z - p[2] > 0.3);
    let up =
        [1.0f32, 2.0, 3.0, 4.0].map(|h| first_after(arm, "climbed", &|p| ground_z - p[2] >= h));
    let goal = first_after(arm, "reached the goal", &|p| {
        (p[0] - hover[0]).hypot(p[1] - hover[1]) <= GOAL_RADIUS_M
    });
    let mut modes: Vec<Mode> = Vec::new();
    let mut disarmed = f64::NAN;
    let mut on_ground = f64::NAN;
    for (t, m) in &px4 {
        match m {
            MavMessage::HEARTBEAT(h) => {
                let armed = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                if modes.last() != Some(&(h.custom_mode, armed)) {
                    modes.push((h.custom_mode, armed));
                }
                if *t > land && !armed && disarmed.is_nan() {
                    disarmed = t - land;
                }
            }
            MavMessage::EXTENDED_SYS_STATE(s)
                if *t > land
                    && s.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    && on_ground.is_nan() =>
            {
                on_ground = t - land
            }
            _ => {}
        }
    }
    assert!(
        on_ground.is_finite(),
        "{}: never on the ground",
        path.display()
    );
    assert!(disarmed.is_finite(), "{}: never disarmed", path.display());
    Timeline {
        modes,
        rise,
        up,
        goal,
        on_ground,
        disarmed,
    }
}

/// Kills the process when the test ends, passing or panicking, so nothing outlives it.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_exit(child: &mut Child, within: Duration, what: &str) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        assert!(
            start.elapsed() < within,
            "{what} did not exit within {within:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The mock's READY line: its vehicle's listening address and its control socket.
fn read_ready(mock: &mut Child) -> (SocketAddr, SocketAddr) {
    let stdout = mock.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { return };
            if let Some(json) = line.strip_prefix("READY ") {
                let _ = tx.send(json.to_string());
            }
        }
    });
    let json = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the mock's READY line");
    let ready: serde_json::Value = serde_json::from_str(&json).expect("READY JSON");
    let addr = |v: &serde_json::Value| -> SocketAddr {
        v.as_str()
            .expect("address")
            .parse()
            .expect("socket address")
    };
    (
        addr(&ready["vehicles"][0]["listen"]),
        addr(&ready["control"]),
    )
}

/// Flies the recording's bridge command line against the mock; returns the mock's tlog.
fn fly_mock(dir: &Path) -> std::path::PathBuf {
    let exe = env!("CARGO_BIN_EXE_laei");
    let tlogs = dir.join("tlogs");
    let mut mock = Guard(
        Command::new(exe)
            .args([
                "mock-px4",
                "--vehicles",
                "1",
                "--listen-base",
                "0",
                "--remote-base",
                "0",
            ])
            .args(["--control", "127.0.0.1:0", "--tlog-dir"])
            .arg(&tlogs)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(dir.join("mock.log")).expect("mock.log"))
            .spawn()
            .expect("start laei mock-px4"),
    );
    let (px4, control) = read_ready(&mut mock.0);
    // The bridge's swarm state goes to a socket nobody reads (the fleet's endpoints may belong to
    // other tests' processes).
    let sink = UdpSocket::bind("127.0.0.1:0").expect("swarm sink");
    let sink_addr = sink.local_addr().expect("sink address");
    let bridge_log = dir.join("bridge.log");
    let mut bridge = Guard(
        Command::new(exe)
            .current_dir(root())
            .args(["bridge", "--fleet", "fleet.toml", "--uav", "1"])
            .args(["--px4", &format!("udpout:{px4}")])
            .args(["--auto-launch", "--exit-after-landing"])
            .args(["--swarm-bind", "127.0.0.1:0"])
            .args(["--swarm-endpoint", &sink_addr.to_string()])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&bridge_log).expect("bridge.log"))
            .spawn()
            .expect("start laei bridge"),
    );
    // The mission takes ~55 s on PX4's clock; the loaded test machine gets a generous margin.
    let status = wait_exit(&mut bridge.0, Duration::from_secs(240), "the bridge");
    assert!(
        status.success(),
        "the bridge failed ({status}):\n{}",
        std::fs::read_to_string(&bridge_log).unwrap_or_default()
    );
    // Let the mock's disarmed heartbeat out (the bridge exits once it sees the disarm), then stop
    // it so it flushes the tlog.
    let mut ctl = TcpStream::connect(control).expect("control socket");
    ctl.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    ctl.write_all(b"{\"cmd\":\"shutdown\"}\n")
        .expect("shutdown");
    let mut reply = String::new();
    let _ = BufReader::new(&ctl).read_line(&mut reply);
    let status = wait_exit(&mut mock.0, Duration::from_secs(30), "the mock");
    assert!(status.success(), "the mock failed: {status}");
    tlogs.join("vehicle-1.tlog")
}

fn compare(real: &Timeline, mock: &Timeline) -> Vec<String> {
    let names = |ms: &[Mode]| ms.iter().map(|m| mode_name(*m)).collect::<Vec<_>>();
    println!("modes, real PX4: {}", names(&real.modes).join(" -> "));
    println!("modes, mock:     {}", names(&mock.modes).join(" -> "));
    let mut bad = Vec::new();
    if real.modes != mock.modes {
        bad.push(format!(
            "mode sequence: real {:?}, mock {:?}",
            names(&real.modes),
            names(&mock.modes)
        ));
    }
    println!("{:<24} {:>9} {:>9} {:>8}", "", "real PX4", "mock", "diff");
    for ((name, r), (_, m)) in real.rows().into_iter().zip(mock.rows()) {
        let diff = (m - r) / r;
        println!("{name:<24} {r:>8.2}s {m:>8.2}s {:>+7.1}%", diff * 100.0);
        if diff.abs() > TOLERANCE {
            bad.push(format!(
                "{name}: real {r:.2} s, mock {m:.2} s ({:+.1} %)",
                diff * 100.0
            ));
        }
    }
    bad
}

#[test]
fn mission_on_the_mock_keeps_real_px4s_timeline_within_15_percent() {
    let real = timeline(&root().join("tests/fixtures/px4-sitl/bridge-mission-real-px4.tlog"));
    let dir = tempfile::tempdir().expect("tempdir");
    let mock = timeline(&fly_mock(dir.path()));
    let bad = compare(&real, &mock);
    assert!(
        bad.is_empty(),
        "the mock strays from PX4:\n{}",
        bad.join("\n")
    );
}

//! The mock against real PX4 on the same command line: `laei bridge --fleet fleet.toml --uav 1
//! --auto-launch --exit-after-landing` flies `laei mock-px4 --vehicles 1` (recording a tlog), and
//! the mission's timeline in that tlog is compared with the one in
//! `tests/fixtures/px4-sitl/bridge-mission-real-px4.tlog`, the same bridge flying PX4 SITL (SIH):
//! the mode sequence must match and each duration (ARM → first rise, ARM → 1/2/3/4 m up,
//! ARM → goal reached, NAV_LAND → on the ground, NAV_LAND → disarmed) be within 15 % of PX4's.
//!
//! The stall recording is flown the same way with the bridge stopped for 5 s as it was; there the
//! timelines are compared up to PX4's offboard-loss failsafe, where today's bridge (which yields
//! for good after its own stall) and the recorded one part.
//!
//! No Python: the tlogs are read with `laei_link::tlog`. The figures are printed as a table
//! (`cargo test --workspace --test mock_vs_px4 -- --nocapture`); docs/px4-sitl-observed.md § 9 quotes them.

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

/// PX4's `custom_mode` for AUTO.RTL (main mode 4, sub mode 5).
const AUTO_RTL: u32 = 0x0504_0000;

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
    /// The client's last setpoint before a gap of more than 0.5 s → the first AUTO.RTL heartbeat
    /// (NaN without one).
    stall_to_rtl: f64,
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
            ("setpoints stop -> RTL", self.stall_to_rtl),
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
    // Without a NAV_LAND (a bridge that yielded for good), the land figures are NaN.
    let land = px4
        .iter()
        .find_map(|(t, m)| match m {
            MavMessage::COMMAND_ACK(a)
                if a.command == MavCmd::MAV_CMD_NAV_LAND
                    && a.result == MavResult::MAV_RESULT_ACCEPTED =>
            {
                Some(*t)
            }
            _ => None,
        })
        .unwrap_or(f64::NAN);
    let setpoints: Vec<f64> = frames
        .iter()
        .filter(|(_, f)| {
            f.header.component_id != 1
                && matches!(f.msg, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))
        })
        .map(|(t, _)| (t - t0) as f64 / 1e6)
        .collect();
    // The setpoints stop: the last one before a gap of more than 0.5 s, or the last one of all
    // (a bridge that never resumes), if an AUTO.RTL heartbeat follows within 5 s.
    let rtl_heartbeats: Vec<f64> = px4
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::HEARTBEAT(h) if h.custom_mode == AUTO_RTL => Some(*t),
            _ => None,
        })
        .collect();
    let stall = setpoints
        .iter()
        .enumerate()
        .map(|(i, t)| (*t, setpoints.get(i + 1).copied().unwrap_or(f64::INFINITY)))
        .find(|(t, next)| next - t > 0.5 && rtl_heartbeats.iter().any(|r| *r > *t && *r < t + 5.0))
        .map_or(f64::NAN, |(t, _)| t);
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
    let hover = if land.is_nan() {
        [f32::NAN; 4]
    } else {
        before(land)
    };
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
    let goal = if land.is_nan() {
        f64::NAN
    } else {
        first_after(arm, "reached the goal", &|p| {
            (p[0] - hover[0]).hypot(p[1] - hover[1]) <= GOAL_RADIUS_M
        })
    };
    let mut stall_to_rtl = f64::NAN;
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
                if *t > stall && h.custom_mode == AUTO_RTL && stall_to_rtl.is_nan() {
                    stall_to_rtl = t - stall;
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
    if land.is_finite() {
        assert!(
            on_ground.is_finite(),
            "{}: never on the ground",
            path.display()
        );
        assert!(disarmed.is_finite(), "{}: never disarmed", path.display());
    }
    Timeline {
        modes,
        rise,
        up,
        goal,
        on_ground,
        disarmed,
        stall_to_rtl,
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

/// The mock's control socket: one JSON request, one JSON line back.
fn control(addr: SocketAddr, req: &str) -> serde_json::Value {
    let mut ctl = TcpStream::connect(addr).expect("control socket");
    ctl.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    ctl.write_all(format!("{req}\n").as_bytes())
        .expect("control request");
    let mut reply = String::new();
    let _ = BufReader::new(&ctl).read_line(&mut reply);
    serde_json::from_str(&reply).unwrap_or(serde_json::Value::Null)
}

/// Stops the bridge process (SIGSTOP) this long after the mock armed, for this long, as the stall
/// recording's bridge was stopped.
#[derive(Clone, Copy)]
struct Stall {
    after_arm_s: f64,
    for_s: f64,
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(ok.success(), "kill {sig} {pid}");
}

/// Flies the recording's bridge command line against the mock; returns the mock's tlog.
fn fly_mock(dir: &Path, stall: Option<Stall>) -> std::path::PathBuf {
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
    let (px4, control_addr) = read_ready(&mut mock.0);
    // The bridge's swarm state goes to a socket nobody reads (the fleet's endpoints may belong to
    // other tests' processes).
    let sink = UdpSocket::bind("127.0.0.1:0").expect("swarm sink");
    let sink_addr = sink.local_addr().expect("sink address");
    let bridge_log = dir.join("bridge.log");
    let mut bridge = Guard(
        Command::new(exe)
            .current_dir(root())
            .args(["bridge", "--fleet", "fleet.toml", "--uav", "1"])
            // The recordings were flown by the LAEI model of their day (v1): the same policy
            // here, so the timelines differ only by the vehicle.
            .arg("--model")
            .arg(root().join("models/candidates/laei-v1"))
            .args(["--px4", &format!("udpout:{px4}")])
            .args(["--auto-launch", "--exit-after-landing"])
            .args(["--swarm-bind", "127.0.0.1:0"])
            .args(["--swarm-endpoint", &sink_addr.to_string()])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&bridge_log).expect("bridge.log"))
            .spawn()
            .expect("start laei bridge"),
    );
    if let Some(st) = stall {
        let start = Instant::now();
        while control(control_addr, r#"{"cmd":"status"}"#)["vehicles"][0]["armed"] != true {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "the mock never armed"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_secs_f64(st.after_arm_s));
        let pid = bridge.0.id();
        signal(pid, "-STOP");
        std::thread::sleep(Duration::from_secs_f64(st.for_s));
        signal(pid, "-CONT");
    }
    // The mission takes ~55 s on PX4's clock; the loaded test machine gets a generous margin.
    let status = wait_exit(&mut bridge.0, Duration::from_secs(240), "the bridge");
    // A stalled bridge yields for good (exit 3, `BridgeYielded`) and exits once PX4's RTL landed.
    let expected = if stall.is_some() { 3 } else { 0 };
    assert_eq!(
        status.code(),
        Some(expected),
        "the bridge's exit ({status}):\n{}",
        std::fs::read_to_string(&bridge_log).unwrap_or_default()
    );
    // Let the mock's disarmed heartbeat out (the bridge exits once it sees the disarm), then stop
    // it so it flushes the tlog.
    control(control_addr, r#"{"cmd":"shutdown"}"#);
    let status = wait_exit(&mut mock.0, Duration::from_secs(30), "the mock");
    assert!(status.success(), "the mock failed: {status}");
    let tlog = tlogs.join("vehicle-1.tlog");
    // LAEI_KEEP_MOCK_TLOGS=DIR keeps the mock's tlog (DIR/<stall|mission>.tlog) for a closer look.
    if let Some(keep) = std::env::var_os("LAEI_KEEP_MOCK_TLOGS") {
        let name = if stall.is_some() { "stall" } else { "mission" };
        let _ = std::fs::create_dir_all(&keep);
        let _ = std::fs::copy(&tlog, Path::new(&keep).join(format!("{name}.tlog")));
    }
    tlog
}

/// Prints the two timelines and returns where they differ: the mode sequences (up to and
/// including the first AUTO.RTL if `upto_rtl`), and each duration PX4's recording has, within
/// [`TOLERANCE`] (setpoints stop → AUTO.RTL apart: see [`rtl_window_ok`]).
fn compare(real: &Timeline, mock: &Timeline, upto_rtl: bool) -> Vec<String> {
    let names = |ms: &[Mode]| ms.iter().map(|m| mode_name(*m)).collect::<Vec<_>>();
    println!("modes, real PX4: {}", names(&real.modes).join(" -> "));
    println!("modes, mock:     {}", names(&mock.modes).join(" -> "));
    let prefix = |ms: &[Mode]| -> Vec<Mode> {
        match ms.iter().position(|m| m.0 == AUTO_RTL) {
            Some(i) if upto_rtl => ms[..=i].to_vec(),
            _ => ms.to_vec(),
        }
    };
    let mut bad = Vec::new();
    if prefix(&real.modes) != prefix(&mock.modes) {
        bad.push(format!(
            "mode sequence: real {:?}, mock {:?}",
            names(&prefix(&real.modes)),
            names(&prefix(&mock.modes))
        ));
    }
    println!("{:<24} {:>9} {:>9} {:>8}", "", "real PX4", "mock", "diff");
    for ((name, r), (_, m)) in real.rows().into_iter().zip(mock.rows()) {
        if r.is_nan()
            || (upto_rtl && name.starts_with("NAV_LAND"))
            || (upto_rtl && name.ends_with("goal reached"))
        {
            continue;
        }
        let diff = (m - r) / r;
        if name.ends_with("RTL") {
            println!("{name:<24} {r:>8.2}s {m:>8.2}s  (both within 1.0-2.1 s)");
        } else {
            println!("{name:<24} {r:>8.2}s {m:>8.2}s {:>+7.1}%", diff * 100.0);
        }
        if name.ends_with("RTL") {
            for (who, x) in [("real", r), ("mock", m)] {
                if !rtl_window_ok(x) {
                    bad.push(format!("{name}: {who} {x:.2} s, not within 1.0..2.1 s"));
                }
            }
        } else if diff.is_nan() || diff.abs() > TOLERANCE {
            bad.push(format!(
                "{name}: real {r:.2} s, mock {m:.2} s ({:+.1} %)",
                diff * 100.0
            ));
        }
    }
    bad
}

/// PX4 fails safe COM_OF_LOSS_T (1 s) after the last setpoint and shows it in its next 1 Hz
/// heartbeat, so the RTL is seen 1.0–2.0 s after the setpoints stop (real 2.0 s, the mock about
/// 1.05 s: the heartbeats' phase, not the failsafe, makes the difference); 0.1 s for the link.
fn rtl_window_ok(x: f64) -> bool {
    (1.0..=2.1).contains(&x)
}

#[test]
fn mission_on_the_mock_keeps_real_px4s_timeline_within_15_percent() {
    let real = timeline(&root().join("tests/fixtures/px4-sitl/bridge-mission-real-px4.tlog"));
    let dir = tempfile::tempdir().expect("tempdir");
    let mock = timeline(&fly_mock(dir.path(), None));
    let bad = compare(&real, &mock, false);
    assert!(
        bad.is_empty(),
        "the mock strays from PX4:\n{}",
        bad.join("\n")
    );
}

/// The stall recording: the bridge stopped (SIGSTOP) for 5 s from 12.73 s after the ARM (its
/// last setpoint before the gap); PX4 failed safe to AUTO.RTL. Up to there the timelines must
/// agree. After it they part by design: the recorded bridge (of that day) resumed its setpoints
/// and PX4 went back to OFFBOARD, while today's bridge sees its own stall, yields for good (exit
/// 3) and leaves the vehicle to PX4's RTL, which lands and disarms it.
#[test]
fn stalled_mission_on_the_mock_fails_safe_as_real_px4_did() {
    let real = timeline(&root().join("tests/fixtures/px4-sitl/bridge-stall-real-px4.tlog"));
    let dir = tempfile::tempdir().expect("tempdir");
    let stall = Stall {
        after_arm_s: 12.73,
        for_s: 5.0,
    };
    let mock = timeline(&fly_mock(dir.path(), Some(stall)));
    let mut bad = compare(&real, &mock, true);
    let rtl = mock.modes.iter().position(|m| m.0 == AUTO_RTL);
    let after: Vec<String> = rtl
        .map(|i| mock.modes[i..].iter().map(|m| mode_name(*m)).collect())
        .unwrap_or_default();
    println!("mock after the failsafe: {}", after.join(" -> "));
    if mock.modes[rtl.unwrap_or(0)..]
        .iter()
        .any(|m| m.1 && m.0 != AUTO_RTL)
    {
        bad.push(format!(
            "the yielded bridge took the vehicle back: {after:?}"
        ));
    }
    if mock.modes.last().is_none_or(|m| m.1) {
        bad.push(format!("PX4's RTL did not end disarmed: {after:?}"));
    }
    assert!(
        bad.is_empty(),
        "the mock strays from PX4:\n{}",
        bad.join("\n")
    );
}

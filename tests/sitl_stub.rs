//! `laei bridge` against `tests/sitl_stub.py`, a PX4 stand-in written with pymavlink that shares
//! no code with ours. The stub checks the bridge's sequence, type masks, frames and heartbeats on
//! the wire and writes a verdict.
//!
//! Needs pymavlink: `./scripts/test.sh` makes `.venv` with it; or point `LAEI_PYTHON` at a Python
//! that has it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> PathBuf {
    if let Ok(p) = std::env::var("LAEI_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        venv.exists(),
        "no Python with pymavlink: run ./scripts/test.sh once (it creates .venv) or set LAEI_PYTHON"
    );
    venv
}

/// Kills the process when the test ends, passing or panicking, so nothing outlives it.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for_file(path: &Path, child: &mut Child, timeout: Duration) -> String {
    let start = Instant::now();
    loop {
        if let Ok(s) = std::fs::read_to_string(path)
            && !s.trim().is_empty()
        {
            return s;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the stub exited early with {status}");
        }
        assert!(
            start.elapsed() < timeout,
            "timed out waiting for {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// At most two stub flights at once: each is a real-time PX4 and a bridge on a 2-core machine.
fn slot() -> impl Drop {
    use std::sync::{Condvar, Mutex};
    static SLOTS: (Mutex<u32>, Condvar) = (Mutex::new(2), Condvar::new());
    struct Slot;
    impl Drop for Slot {
        fn drop(&mut self) {
            *SLOTS.0.lock().unwrap_or_else(|e| e.into_inner()) += 1;
            SLOTS.1.notify_one();
        }
    }
    let mut free = SLOTS.0.lock().unwrap_or_else(|e| e.into_inner());
    while *free == 0 {
        free = SLOTS.1.wait(free).unwrap_or_else(|e| e.into_inner());
    }
    *free -= 1;
    Slot
}

/// How a flight against the stub is wired.
#[derive(Default)]
struct Flight<'a> {
    /// Arguments for the stub (`--scenario …`).
    stub: &'a [&'a str],
    /// Arguments for `laei bridge` besides its links.
    bridge: &'a [&'a str],
    /// The stub plays the supervisor too: the bridge sends its swarm state to the stub.
    operator: bool,
    /// The stub SIGSTOPs the bridge: it gets the bridge's pid.
    stall: bool,
    /// The bridge exits by itself at the end (`--exit-after-landing`).
    bridge_exits: bool,
}

fn fly_with(f: Flight) -> serde_json::Value {
    let _slot = slot();
    let dir = tempfile::tempdir().expect("tempdir");
    let (port_file, verdict) = (dir.path().join("port"), dir.path().join("verdict.json"));
    let (swarm_file, pid_file) = (dir.path().join("swarm-port"), dir.path().join("bridge.pid"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut stub_cmd = Command::new(python());
    stub_cmd
        .arg(root.join("tests/sitl_stub.py"))
        .arg("--port-file")
        .arg(&port_file)
        .arg("--verdict")
        .arg(&verdict)
        .args(f.stub)
        .stdout(Stdio::null());
    if f.operator {
        stub_cmd.arg("--swarm-port-file").arg(&swarm_file);
    }
    if f.stall {
        stub_cmd.arg("--bridge-pid-file").arg(&pid_file);
    }
    let mut stub = Guard(stub_cmd.spawn().expect("start the pymavlink stub"));
    let port = wait_for_file(&port_file, &mut stub.0, Duration::from_secs(30));
    let mut bridge_cmd = Command::new(env!("CARGO_BIN_EXE_laei"));
    bridge_cmd
        .current_dir(root)
        .args([
            "bridge",
            "--uav",
            "1",
            "--px4",
            &format!("udpout:127.0.0.1:{}", port.trim()),
            "--swarm-bind",
            "127.0.0.1:0",
        ])
        .args(f.bridge)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if f.operator {
        let swarm = wait_for_file(&swarm_file, &mut stub.0, Duration::from_secs(30));
        bridge_cmd.args(["--swarm-endpoint", &format!("127.0.0.1:{}", swarm.trim())]);
    }
    if f.bridge_exits {
        bridge_cmd.arg("--exit-after-landing");
    }
    let mut bridge = Guard(bridge_cmd.spawn().expect("start the bridge"));
    if f.stall {
        std::fs::write(&pid_file, bridge.0.id().to_string()).expect("pid file");
    }
    let verdict_text = wait_for_file(&verdict, &mut stub.0, Duration::from_secs(150));
    let _ = stub.0.wait();
    if f.bridge_exits {
        let start = Instant::now();
        while bridge.0.try_wait().expect("wait").is_none() {
            assert!(
                start.elapsed() < Duration::from_secs(15),
                "the bridge did not exit after landing"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    // LAEI_STUB_VERDICTS=DIR keeps each verdict (DIR/<scenario>.json) for the docs' figures.
    if let Some(keep) = std::env::var_os("LAEI_STUB_VERDICTS") {
        let name = f
            .stub
            .windows(2)
            .find(|w| w[0] == "--scenario")
            .map_or("mission", |w| w[1]);
        let _ = std::fs::create_dir_all(&keep);
        let _ = std::fs::write(Path::new(&keep).join(format!("{name}.json")), &verdict_text);
    }
    serde_json::from_str(&verdict_text).expect("verdict JSON")
}

fn fly(extra: &[&str], bridge_exits: bool) -> serde_json::Value {
    fly_with(Flight {
        stub: extra,
        bridge: &["--auto-launch"],
        bridge_exits,
        ..Flight::default()
    })
}

#[test]
fn bridge_flies_a_mission_against_an_independent_pymavlink_px4() {
    let v = fly(&["--expect-alt", "5"], true);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

#[test]
fn bridge_does_not_fight_a_pilot_who_takes_over() {
    let v = fly(&["--scenario", "pilot"], false);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

#[test]
fn without_a_launch_the_bridge_never_arms_nor_streams() {
    let v = fly_with(Flight {
        stub: &["--scenario", "no-launch", "--duration-max", "12"],
        ..Flight::default()
    });
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
    assert_eq!(v["stats"]["setpoints"], 0, "{v:#}");
}

#[test]
fn an_operator_launch_is_refused_until_px4_is_ready_then_flies() {
    let v = fly_with(Flight {
        stub: &["--scenario", "operator", "--expect-alt", "5"],
        operator: true,
        bridge_exits: true,
        ..Flight::default()
    });
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

#[test]
fn an_outside_disarm_before_offboard_is_final() {
    let v = fly(&["--scenario", "disarm-after-arm"], false);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
    assert_eq!(v["stats"]["arm_count"], 1, "{v:#}");
}

#[test]
fn a_pilot_switching_to_posctl_before_offboard_is_not_fought() {
    let v = fly(&["--scenario", "posctl-before-offboard"], false);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

#[test]
fn a_refusing_px4_gets_three_arms_and_no_more() {
    let v = fly(&["--scenario", "refuse-arm"], false);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
    assert_eq!(v["stats"]["arm_count"], 3, "{v:#}");
}

#[test]
fn a_sigstopped_bridge_whose_socket_was_flooded_never_takes_the_vehicle_back() {
    let v = fly_with(Flight {
        stub: &["--scenario", "stall"],
        bridge: &["--auto-launch"],
        stall: true,
        bridge_exits: true,
        ..Flight::default()
    });
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
    assert_eq!(v["stats"]["setpoints_after_event"], 0, "{v:#}");
}

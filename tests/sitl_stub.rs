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

fn fly(extra: &[&str], bridge_exits: bool) -> serde_json::Value {
    let dir = tempfile::tempdir().expect("tempdir");
    let (port_file, verdict) = (dir.path().join("port"), dir.path().join("verdict.json"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut stub = Guard(
        Command::new(python())
            .arg(root.join("tests/sitl_stub.py"))
            .arg("--port-file")
            .arg(&port_file)
            .arg("--verdict")
            .arg(&verdict)
            .args(extra)
            .stdout(Stdio::null())
            .spawn()
            .expect("start the pymavlink stub"),
    );
    let port = wait_for_file(&port_file, &mut stub.0, Duration::from_secs(30));
    let mut bridge = Guard(
        Command::new(env!("CARGO_BIN_EXE_laei"))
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
            .args(if bridge_exits {
                &["--exit-after-landing"][..]
            } else {
                &[][..]
            })
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the bridge"),
    );
    let verdict_text = wait_for_file(&verdict, &mut stub.0, Duration::from_secs(150));
    let _ = stub.0.wait();
    if bridge_exits {
        let start = Instant::now();
        while bridge.0.try_wait().expect("wait").is_none() {
            assert!(
                start.elapsed() < Duration::from_secs(15),
                "the bridge did not exit after landing"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    serde_json::from_str(&verdict_text).expect("verdict JSON")
}

#[test]
fn bridge_flies_a_mission_against_an_independent_pymavlink_px4() {
    let v = fly(&["--expect-alt", "5"], true);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

#[test]
fn bridge_does_not_fight_a_pilot_who_takes_over() {
    let v = fly(&["--failsafe-test"], false);
    assert_eq!(v["ok"], true, "the stub found problems: {v:#}");
}

//! MAVSDK-Python's plain offboard velocity example (`tests/mavsdk_offboard.py`: arm, one
//! velocity setpoint, `offboard.start()` at once, climb, fly forward, stop, land) flies
//! `laei mock-px4` as it flies PX4 SITL: the mock streams to MAVSDK's `udpin` port from boot, as
//! PX4 SITL streams to 14540, and MAVSDK answers from there.
//!
//! Needs MAVSDK-Python (mavsdk 3.x, which bundles mavsdk_server): `./scripts/test.sh` makes
//! `.venv` from tests/requirements.txt; or point `LAEI_PYTHON` at a Python that has it.

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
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
        "no Python with mavsdk: run ./scripts/test.sh once (it creates .venv) or set LAEI_PYTHON"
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

/// A UDP port free a moment ago (bound to port 0, then closed) for MAVSDK to listen on.
fn free_udp_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").expect("bind a free port");
    s.local_addr().expect("local address").port()
}

/// Waits for the mock's `READY {json}` line on its stdout (it streams to the remote from then).
fn wait_ready(mock: &mut Child) {
    let stdout = mock.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { return };
            if line.starts_with("READY ") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(60))
        .expect("the mock's READY line");
}

#[test]
fn mavsdk_python_offboard_velocity_example_flies_the_mock() {
    let dir = tempfile::tempdir().expect("tempdir");
    let port = free_udp_port();
    let mut mock = Guard(
        Command::new(env!("CARGO_BIN_EXE_laei"))
            .args(["mock-px4", "--vehicles", "1", "--listen-base", "0"])
            .args([
                "--remote-host",
                "127.0.0.1",
                "--remote-base",
                &port.to_string(),
            ])
            .args(["--control", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(dir.path().join("mock.log")).expect("mock.log"))
            .spawn()
            .expect("start laei mock-px4"),
    );
    wait_ready(&mut mock.0);
    let verdict_path = dir.path().join("verdict.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavsdk_offboard.py");
    let mut mavsdk = Guard(
        Command::new(python())
            .arg(&script)
            .args(["--port", &port.to_string(), "--timeout", "90"])
            .arg("--verdict")
            .arg(&verdict_path)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.path().join("mavsdk.log")).expect("mavsdk.log"))
            .spawn()
            .expect("start tests/mavsdk_offboard.py (needs MAVSDK-Python: ./scripts/test.sh)"),
    );
    // The flight takes ~30 s; MAVSDK's connection and health, and a loaded machine, get a margin.
    let start = Instant::now();
    let status = loop {
        if let Some(s) = mavsdk.0.try_wait().expect("wait") {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the MAVSDK flight did not end in 300 s"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let log = std::fs::read_to_string(dir.path().join("mavsdk.log")).unwrap_or_default();
    let text = std::fs::read_to_string(&verdict_path)
        .unwrap_or_else(|_| panic!("no verdict ({status}); the script's stderr:\n{log}"));
    println!("verdict: {text}");
    let v: serde_json::Value = serde_json::from_str(&text).expect("verdict JSON");
    assert!(
        status.success() && v["ok"] == true,
        "the flight failed: {v:#}\n{log}"
    );
    let num = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert!(num("max_up_m") > 3.0, "climbed: {v}");
    assert!(num("forward_m") > 3.0, "flew forward: {v}");
    assert_eq!(v["landed_state"], "ON_GROUND", "{v}");
    assert_eq!(v["armed"], false, "{v}");
    let modes: Vec<&str> = v["modes"]
        .as_array()
        .expect("modes")
        .iter()
        .filter_map(|m| m.as_str())
        .collect();
    let pos = |m: &str| modes.iter().position(|x| *x == m);
    let (offboard, land) = (pos("OFFBOARD"), pos("LAND"));
    assert!(
        offboard.is_some() && land.is_some() && offboard < land,
        "OFFBOARD then LAND: {modes:?}"
    );
}

//! `laei mock-px4`'s GCS links as a ground station sees them: each vehicle streams from boot to
//! the ground station's port (PX4 SITL: 18570 + i → 14550) with its own system id, and
//! `tests/gcs_client.py` (pymavlink, no code shared with ours) reads and sets parameters, lists
//! missions and switches modes on every vehicle's GCS port, with two ground stations on one.
//!
//! Needs pymavlink: `./scripts/test.sh` makes `.venv` with it; or point `LAEI_PYTHON` at a Python
//! that has it.

use laei_link::frame::Framer;
use laei_mock_px4::Ready;
use std::collections::BTreeSet;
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
        "no Python with pymavlink: run ./scripts/test.sh once (it creates .venv) or set LAEI_PYTHON"
    );
    venv
}

/// Kills the mock when the test ends, passing or panicking.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `laei mock-px4 --vehicles 3` on free ports, its GCS links streaming to `gcs_remote`.
fn mock(gcs_remote: &str) -> (Guard, Ready) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_laei"))
        .args(["mock-px4", "--vehicles", "3"])
        .args([
            "--listen-base",
            "0",
            "--remote-base",
            "0",
            "--gcs-base",
            "0",
        ])
        .args([
            "--gcs-remote",
            gcs_remote,
            "--prearm-s",
            "0",
            "--duration",
            "120",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn laei mock-px4");
    let stdout = child.stdout.take().expect("stdout piped");
    let guard = Guard(child);
    let mut lines = BufReader::new(stdout).lines();
    let ready = loop {
        let line = lines
            .next()
            .expect("mock exited before READY")
            .expect("read");
        if let Some(json) = line.strip_prefix("READY ") {
            break serde_json::from_str::<Ready>(json).expect("READY json");
        }
    };
    (guard, ready)
}

#[test]
fn gcs_links_stream_to_the_ground_station_port_from_boot_one_sysid_each() {
    // Stands in for QGroundControl on 14550: it never sends anything.
    let qgc = UdpSocket::bind("127.0.0.1:0").expect("bind");
    qgc.set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let port = qgc.local_addr().expect("addr").port();
    let (_mock, ready) = mock(&format!("127.0.0.1:{port}"));
    assert_eq!(ready.vehicles.len(), 3);
    let gcs_ports: BTreeSet<u16> = ready.vehicles.iter().map(|v| v.gcs.port()).collect();
    assert_eq!(gcs_ports.len(), 3, "{ready:?}");
    assert!(!gcs_ports.contains(&0));
    for v in &ready.vehicles {
        assert_eq!(v.gcs_remote.map(|a| a.port()), Some(port));
        assert_ne!(v.gcs, v.listen);
    }
    let mut framer = Framer::new();
    let mut heartbeats = BTreeSet::new();
    let mut from_ports = BTreeSet::new();
    let start = Instant::now();
    let mut buf = [0u8; 65_536];
    while heartbeats.len() < 3 && start.elapsed() < Duration::from_secs(5) {
        let Ok((n, from)) = qgc.recv_from(&mut buf) else {
            continue;
        };
        for f in framer.push_datagram(&buf[..n]) {
            if matches!(f.msg, mavlink::dialects::common::MavMessage::HEARTBEAT(_)) {
                heartbeats.insert(f.header.system_id);
                from_ports.insert(from.port());
            }
        }
    }
    assert_eq!(heartbeats.len(), 3, "heartbeats from sysids {heartbeats:?}");
    assert_eq!(from_ports, gcs_ports, "each from its vehicle's GCS port");
}

#[test]
fn a_pymavlink_gcs_reads_and_sets_params_lists_missions_and_switches_modes() {
    let (_mock, ready) = mock("none");
    let dir = tempfile::tempdir().expect("tempdir");
    let verdict = dir.path().join("verdict.json");
    let ports: Vec<String> = ready
        .vehicles
        .iter()
        .map(|v| v.gcs.port().to_string())
        .collect();
    let status = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gcs_client.py"))
        .arg("--ports")
        .arg(ports.join(","))
        .arg("--verdict")
        .arg(&verdict)
        .status()
        .expect("run tests/gcs_client.py");
    assert!(status.success(), "gcs_client.py: {status}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&verdict).expect("verdict")).expect("json");
    assert_eq!(v["ok"], true, "{v}");
    assert_eq!(v["sysids"], serde_json::json!([1, 2, 3]), "{v}");
}

//! Bad input and faults at the process level: clear errors, no panics, nothing lost.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn laei() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn invalid_fleet_files_exit_non_zero_naming_the_field() {
    for (file, field) in [
        (
            "config/tests/fixtures/invalid-unknown-field.toml",
            "goal_raduis",
        ),
        ("config/tests/fixtures/invalid-nan.toml", "guidance.v_max"),
        (
            "config/tests/fixtures/invalid-duplicate-id.toml",
            "uav[id=1].id",
        ),
        (
            "config/tests/fixtures/invalid-duplicate-port.toml",
            "uav[id=2].px4",
        ),
    ] {
        for sub in [
            &["bridge", "--uav", "1", "--fleet", file][..],
            &["mock-px4", "--fleet", file][..],
            &["demo", "--fleet", file][..],
            &["mothership", "--fleet", file][..],
        ] {
            let out = laei().args(sub).output().expect("run");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{sub:?} accepted {file}");
            assert!(err.contains(field), "{sub:?}: {err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}

#[test]
fn the_console_says_when_the_mothership_is_unreachable_and_a_damaged_key_is_refused() {
    // Port 1 on loopback: nothing listens there.
    let out = laei()
        .args(["fleet", "status", "--admin", "127.0.0.1:1"])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("unreachable at 127.0.0.1:1"), "{err}");
    // A truncated key file is a start-up error naming the file, and never printed.
    let dir = tempfile::tempdir().expect("tmp");
    let key = dir.path().join("swarm.key");
    std::fs::write(&key, "0123456789abcdef").expect("write");
    let text = std::fs::read_to_string("fleet.toml")
        .expect("fleet")
        .replace(
            "key_file = \"\"",
            &format!("key_file = {:?}", key.display().to_string()),
        );
    let fleet = dir.path().join("fleet.toml");
    std::fs::write(&fleet, text).expect("write");
    let out = laei()
        .args([
            "mothership",
            "--admin",
            "off",
            "--bind",
            "127.0.0.1:0",
            "--fleet",
        ])
        .arg(&fleet)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("swarm.key") && err.contains("64 hex digits"),
        "{err}"
    );
    assert!(!err.contains("0123456789abcdef"), "{err}");
}

#[test]
fn unknown_uav_and_bad_link_are_clear_errors() {
    let out = laei().args(["bridge", "--uav", "9"]).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no [[uav]] with id 9"));
    let out = laei()
        .args(["bridge", "--uav", "1", "--px4", "udp-in:1.2.3.4"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad connection string"));
}

#[test]
fn a_missing_or_mismatched_model_is_a_clear_start_up_error() {
    for sub in [
        &["bridge", "--uav", "1", "--model", "/nonexistent/model"][..],
        &["demo", "--model", "/nonexistent/model"][..],
        &["eval", "--seeds", "0", "--model", "/nonexistent/model"][..],
    ] {
        let out = laei().args(sub).output().expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{sub:?} started without a model");
        assert!(err.contains("/nonexistent/model"), "{sub:?}: {err}");
        assert!(err.contains("--controller fallback"), "{sub:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // A model whose input is not the metadata's observation: refused, naming both shapes.
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::copy(
        "policy/tests/fixtures/wrong-input.onnx",
        dir.path().join("policy.onnx"),
    )
    .expect("copy");
    std::fs::copy(
        "models/laei/metadata.json",
        dir.path().join("metadata.json"),
    )
    .expect("copy");
    let out = laei()
        .args(["bridge", "--uav", "1", "--model"])
        .arg(dir.path())
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("40") && err.contains("[batch, 50]"), "{err}");
}

/// Kills the process when the test ends, passing or panicking, so nothing outlives it.
struct Guard(std::process::Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn interrupt(child: &std::process::Child) {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
}

/// A PX4 that never answers: the bridge says so, keeps trying, and does not panic. Garbage on its
/// PX4 socket is dropped and counted.
#[test]
fn silent_px4_and_garbage_bytes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let summary = dir.path().join("summary.json");
    // A UDP port that swallows everything and never answers.
    let sink = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let child = laei()
        .args([
            "bridge",
            "--uav",
            "1",
            "--px4",
            &format!("udpout:{}", sink.local_addr().expect("addr")),
            "--swarm-bind",
            "127.0.0.1:0",
            "--summary",
        ])
        .arg(&summary)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut child = Guard(child);
    // The bridge talks first (heartbeat): learn its address from that and throw garbage back.
    sink.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let mut buf = [0u8; 512];
    let (_, bridge_addr) = sink
        .recv_from(&mut buf)
        .expect("the bridge sends its heartbeat");
    assert_eq!(buf[0], 0xFD, "MAVLink 2");
    for i in 0..50u8 {
        let junk: Vec<u8> = (0..40).map(|k| k ^ i.wrapping_mul(31)).collect();
        sink.send_to(&junk, bridge_addr).expect("send");
        sink.send_to(&[0xFD, 0x09, 0x00], bridge_addr)
            .expect("send truncated");
    }
    // Garbage on the swarm socket too: the bridge logs where it listens.
    let stderr = child.0.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let swarm_port: u16 = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(5))
            .expect("the bridge logs its sockets");
        if let Some(rest) = line.split("swarm=Some(").nth(1) {
            let addr = rest.split(')').next().expect("address");
            break addr
                .rsplit(':')
                .next()
                .and_then(|p| p.parse().ok())
                .expect("port");
        }
    };
    for junk in [
        &b"not json"[..],
        b"{\"v\":1}",
        b"{\"v\":99,\"id\":2}",
        &[0xFF; 64],
    ] {
        sink.send_to(junk, ("127.0.0.1", swarm_port))
            .expect("send swarm junk");
    }
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(6) {
        assert!(
            child.0.try_wait().expect("wait").is_none(),
            "the bridge must keep running"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    interrupt(&child.0);
    let status = child.0.wait().expect("wait");
    let err = reader.join().expect("stderr reader");
    assert!(status.success(), "{err}");
    assert!(err.contains("no heartbeat from PX4"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).expect("summary")).expect("json");
    assert_eq!(s["final_phase"], "wait_px4");
    assert_eq!(s["setpoints_sent"], 0, "never streams without PX4");
    assert!(s["px4_garbage_bytes"].as_u64().expect("garbage") > 0, "{s}");
    assert!(s["px4_bad_frames"].as_u64().expect("bad frames") > 0, "{s}");
    assert_eq!(s["swarm_rejected"], 4, "{s}");
}

#[test]
fn an_unsigned_swarm_link_is_refused_unless_the_fleet_file_allows_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let text = std::fs::read_to_string("fleet.toml").expect("fleet");
    assert!(text.contains("allow_unsigned = true"));
    let fleet = dir.path().join("fleet.toml");
    // The line gone: the default, refused.
    let refused: String = text
        .lines()
        .filter(|l| !l.starts_with("allow_unsigned"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&fleet, refused).expect("write");
    for args in [
        &[
            "mothership",
            "--admin",
            "off",
            "--bind",
            "127.0.0.1:0",
            "--fleet",
        ][..],
        &["bridge", "--uav", "1", "--fleet"][..],
    ] {
        let out = laei().args(args).arg(&fleet).output().expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} started unsigned");
        assert!(
            err.contains("unsigned") && err.contains("allow_unsigned = true"),
            "{args:?}: {err}"
        );
    }
}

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
        .stdout(Stdio::piped())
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
    // Garbage on the swarm socket too.
    let stderr = child.0.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    // Where its swarm socket is: its machine-readable READY line on stdout.
    let stdout = child.0.stdout.take().expect("stdout");
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = ready_tx.send(line);
        }
    });
    let ready = ready_rx
        .recv_timeout(Duration::from_secs(5))
        .expect("the bridge prints its READY line");
    let ready: serde_json::Value =
        serde_json::from_str(ready.strip_prefix("READY ").expect("READY line")).expect("json");
    let swarm_port: u16 = ready["swarm"]
        .as_str()
        .and_then(|a| a.rsplit(':').next()?.parse().ok())
        .expect("swarm port");
    assert_eq!(ready["uav"], 1, "{ready}");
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

/// Issue 20: a restarted mothership never picks an earlier run's goals and failed UAVs up
/// silently. With a journal there it needs `--resume` or `--fresh`; `--fresh` keeps the old one.
#[test]
fn a_journal_from_an_earlier_run_needs_resume_or_fresh() {
    let dir = tempfile::tempdir().expect("tmp");
    let journal = dir.path().join("primary.journal.json");
    let snap = r#"{"format":"laei-journal/1","term":3,"epoch":5,"goals":{},"failed":[3],
        "eta":{},"recoveries":1,"command_seq":0,"acked":{}}"#;
    let base = |extra: &[&str]| {
        let mut c = laei();
        c.args(["mothership", "--fleet", "fleet.toml", "--admin", "off"])
            .args(["--bind", "127.0.0.1:0", "--journal"])
            .arg(&journal)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    };
    std::fs::write(&journal, snap).expect("journal");
    let out = base(&[]).output().expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started on an old journal unasked");
    assert!(
        err.contains("--resume") && err.contains("--fresh") && err.contains("epoch 5"),
        "{err}"
    );
    for (flag, says) in [("--resume", "resuming from"), ("--fresh", "starting fresh")] {
        std::fs::write(&journal, snap).expect("journal");
        let mut child = base(&[flag]).spawn().expect("spawn");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("READY");
        assert!(line.starts_with("READY"), "{flag}: {line}");
        let _ = child.kill();
        let out = child.wait_with_output().expect("wait");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{flag}: {err}");
    }
    // --fresh moved the old journal aside, whole.
    let old = std::fs::read_to_string(dir.path().join("primary.journal.json.old")).expect("old");
    assert!(old.contains("\"epoch\":5"), "{old}");
}

/// Issue 20: `laei fleet status | head -1` exits quietly instead of panicking on the closed
/// pipe, and `--json` errors are JSON on stdout.
#[test]
fn a_closed_pipe_is_quiet_and_json_errors_are_json() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut ms = laei()
        .args([
            "mothership",
            "--fleet",
            "fleet.toml",
            "--admin",
            "127.0.0.1:0",
        ])
        .args(["--bind", "127.0.0.1:0", "--fresh", "--journal"])
        .arg(dir.path().join("j.json"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let mut line = String::new();
    BufReader::new(ms.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("READY");
    let ready: serde_json::Value =
        serde_json::from_str(line.trim_start_matches("READY ").trim()).expect("READY json");
    let admin = ready["admin"].as_str().expect("admin").to_string();
    let mut status = laei()
        .args(["fleet", "--admin", &admin, "status"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(status.stdout.take()); // the reader is gone before anything is printed
    let out = status.wait_with_output().expect("wait");
    let _ = ms.kill();
    let _ = ms.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(0), "{err}");

    let out = laei()
        .args(["fleet", "--admin", "127.0.0.1:1", "--json", "status"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["ok"], false);
    assert!(
        v["error"].as_str().expect("error").contains("unreachable"),
        "{v}"
    );
}

/// Issue 20: `laei mock-px4` on Ctrl-C ends like a `shutdown`: exit 0 and its `--report` written.
#[test]
fn the_mock_on_ctrl_c_exits_cleanly_and_writes_its_report() {
    let dir = tempfile::tempdir().expect("tmp");
    let report = dir.path().join("world.json");
    let mut mock = laei()
        .args(["mock-px4", "--vehicles", "1", "--listen-base", "0"])
        .args([
            "--remote-base",
            "0",
            "--gcs-base",
            "0",
            "--gcs-remote",
            "none",
        ])
        .arg("--report")
        .arg(&report)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut line = String::new();
    BufReader::new(mock.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("READY");
    assert!(line.starts_with("READY"), "{line}");
    interrupt(&mock);
    let out = mock.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).expect("report")).expect("json");
    assert!(r.is_object(), "{r}");
}

/// Issue 20: two demos on one output directory: the second is refused, naming the first.
#[test]
fn a_second_demo_on_the_same_output_directory_is_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    // A live process holds the directory (this test's own process stands in for a demo).
    std::fs::write(
        dir.path().join(".demo.lock"),
        std::process::id().to_string(),
    )
    .expect("lock");
    let out = laei()
        .args(["demo", "--gcs-base", "0", "--gcs-remote", "none", "--out"])
        .arg(dir.path())
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("another laei demo") && err.contains(&std::process::id().to_string()),
        "{err}"
    );
}

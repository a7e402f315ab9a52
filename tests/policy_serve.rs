//! `laei policy-serve` and `laei eval --remote-policy` as processes over loopback UDP: the
//! remote actions equal local inference, round trips are timed, garbage does not stop the
//! server, and a server that is not there is a clear error.
//! (CI runs the same pair with the server under qemu-aarch64: scripts/edge-in-the-loop.sh.)

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn laei() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn the_simulator_flies_with_the_policy_on_a_remote_server() {
    let mut server = laei()
        .args(["policy-serve", "--bind", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let mut out = BufReader::new(server.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("READY");
    let ready: serde_json::Value =
        serde_json::from_str(line.trim().strip_prefix("READY ").expect("READY line"))
            .expect("json");
    let addr = ready["addr"].as_str().expect("addr").to_string();
    // Garbage first: dropped, the server keeps serving.
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.send_to(b"definitely not an observation", &addr)
        .expect("send");
    let dir = tempfile::tempdir().expect("tmp");
    let status = laei()
        .args([
            "eval",
            "--seeds",
            "0",
            "--methods",
            "LAEI,PPO",
            "--remote-policy",
            &addr,
        ])
        .arg("--out")
        .arg(dir.path())
        .stdout(Stdio::null())
        .status()
        .expect("eval");
    assert!(status.success());
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("summary.json")).expect("summary"),
    )
    .expect("json");
    let edge = &summary["edge"];
    assert!(
        edge["round_trips"].as_u64().expect("round trips") > 500,
        "{edge}"
    );
    assert_eq!(edge["mismatches"].as_u64(), Some(0), "{edge}");
    assert!(edge["rtt_median_us"].as_f64().expect("median") > 0.0);
    assert!(edge["rtt_p99_us"].as_f64() >= edge["rtt_median_us"].as_f64());
    // The remote-flown LAEI still completes the canonical scenario without a collision.
    let laei = summary["canonical_runs"]
        .as_array()
        .and_then(|r| r.iter().find(|e| e["method"] == "LAEI"))
        .expect("LAEI run");
    assert_eq!(laei["completed"], true);
    assert_eq!(laei["collisions_uav"], 0);
    let _ = Command::new("kill").arg(server.id().to_string()).status();
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut out, &mut rest);
    let _ = server.wait();
    let stats: serde_json::Value = serde_json::from_str(rest.trim()).expect("final counters");
    assert_eq!(
        stats["malformed"], 1,
        "the garbage is counted (and was not answered)"
    );
    assert!(stats["answered"].as_u64() > Some(500));
}

#[test]
fn a_missing_policy_server_is_a_clear_error() {
    // Bind a port and close it again: nothing answers there.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("port")
        .port();
    let dir = tempfile::tempdir().expect("tmp");
    let out = laei()
        .args([
            "eval",
            "--seeds",
            "0",
            "--methods",
            "LAEI",
            "--remote-policy",
        ])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--out")
        .arg(dir.path())
        .output()
        .expect("eval");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("no answer from the policy server") || err.contains("receive an action"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

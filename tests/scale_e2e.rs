//! `laei scale`, end to end and small (issue #6): three bridge processes under the real
//! motherships, with the console probed and /proc sampled throughout; the summary carries the
//! supervisor's own round timings, the console's latency and every process's CPU and RSS.

use std::process::Command;

#[test]
fn a_quick_scale_run_measures_the_supervisor_the_console_and_the_processes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(env!("CARGO_BIN_EXE_laei"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["scale", "--uavs", "3", "--quick", "--out"])
        .arg(dir.path())
        .output()
        .expect("run laei scale");
    assert!(
        out.status.success(),
        "scale failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(dir.path().join("summary.json")).expect("summary.json");
    let s: serde_json::Value = serde_json::from_slice(&bytes).expect("JSON");
    let row = &s["rows"][0];
    assert_eq!(row["uavs"], 3);
    assert_eq!(row["ok"], true, "{row:#}");
    assert_eq!(row["reached"], 3);
    assert_eq!(row["collisions"], 0);
    let sup = &row["supervisor"];
    assert!(sup["tick"]["count"].as_u64().unwrap_or(0) > 100, "{sup:#}");
    assert!(
        sup["message"]["count"].as_u64().unwrap_or(0) > 100,
        "{sup:#}"
    );
    assert!(sup["admin"]["count"].as_u64().unwrap_or(0) > 10, "{sup:#}");
    let api = &row["console_api"];
    assert!(api["count"].as_u64().unwrap_or(0) > 10, "{api:#}");
    assert!(api["failures"].as_u64().unwrap_or(99) <= 2, "{api:#}");
    assert!(api["p99_ms"].as_f64().is_some_and(|v| v > 0.0), "{api:#}");
    let usage = &row["usage"];
    assert_eq!(usage["bridge"]["processes"], 3, "{usage:#}");
    for kind in [
        "mock-px4",
        "mothership-primary",
        "mothership-backup",
        "bridge",
    ] {
        assert!(
            usage[kind]["peak_rss_mb_max"]
                .as_f64()
                .is_some_and(|m| m > 1.0),
            "{kind}: {usage:#}"
        );
    }
    assert!(dir.path().join("summary.md").exists());
}

//! Issue 21: the fleet map in a real headless Chromium during a `laei demo` with UAV 3 killed,
//! the admin API behind a token (tests/map_browser.py does the browser part with selenium).

use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::Kill;

#[test]
fn the_map_shows_the_swarm_live_a_kill_and_a_hold_in_headless_chromium() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = tempfile::tempdir().expect("tmp");
    let token = "map-test-token-7f3a";
    let token_file = dir.path().join("admin.token");
    std::fs::write(&token_file, token).expect("token");
    let fleet_text = std::fs::read_to_string(format!("{root}/fleet.toml")).expect("fleet");
    assert!(fleet_text.contains("admin_token_file = \"\""));
    let fleet = dir.path().join("fleet.toml");
    std::fs::write(
        &fleet,
        fleet_text.replace(
            "admin_token_file = \"\"",
            &format!("admin_token_file = {:?}", token_file.display().to_string()),
        ),
    )
    .expect("fleet copy");
    let out = dir.path().join("out");
    let mut demo = Kill(
        Command::new(env!("CARGO_BIN_EXE_laei"))
            .current_dir(root)
            .arg("demo")
            .arg("--fleet")
            .arg(&fleet)
            .args(["--model", &format!("{root}/models/laei")])
            .arg("--out")
            .arg(&out)
            .args(["--gcs-base", "0", "--gcs-remote", "none"])
            .args(["--kill-uav", "3", "--at", "14", "--hold-open", "5"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("demo"),
    );
    let rx = common::stderr_lines(&mut demo.0);
    let ready = common::demo_ready(&out, &mut demo.0, Duration::from_secs(60), || {
        rx.try_iter().collect::<Vec<_>>().join("\n")
    });
    let url = ready["fleet_map"]
        .as_str()
        .expect("the demo's ready.json names the fleet map")
        .to_string();
    assert!(
        url.starts_with("http://127.0.0.1:") && url.contains("?peer="),
        "{url}"
    );
    let python =
        std::env::var("LAEI_PYTHON").unwrap_or_else(|_| format!("{root}/.venv/bin/python"));
    // Kept after the test, under the target directory: target/tmp/fleet-map/map.png.
    let shots = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("fleet-map");
    std::fs::create_dir_all(&shots).expect("screenshot directory");
    let browser = Command::new(python)
        .arg(format!("{root}/tests/map_browser.py"))
        .args([&url, token])
        .arg(&shots)
        .output()
        .expect("run tests/map_browser.py (scripts/test.sh sets up .venv with selenium)");
    let said = format!(
        "{}\n{}",
        String::from_utf8_lossy(&browser.stdout),
        String::from_utf8_lossy(&browser.stderr)
    );
    assert!(browser.status.success(), "{said}");
    assert!(said.contains("wrong or missing token"), "{said}");
    for shot in ["map.png", "map-after-kill.png"] {
        let size = std::fs::metadata(shots.join(shot)).map_or(0, |m| m.len());
        assert!(size > 20_000, "{shot}: {size} bytes\n{said}");
    }
    println!("{said}screenshots in {}", shots.display());
}

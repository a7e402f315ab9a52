//! The README's main command, end to end: five real `laei bridge` processes fly the shipped
//! fleet against a real `laei mock-px4` process over loopback UDP MAVLink.

use laei_link::MavMessage;
use std::process::Command;

fn demo(args: &[&str]) -> (std::process::Output, serde_json::Value, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(env!("CARGO_BIN_EXE_laei"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "--out"])
        .arg(dir.path())
        .args(args)
        .output()
        .expect("run laei demo");
    let summary = std::fs::read(dir.path().join("summary.json")).unwrap_or_else(|_| {
        panic!(
            "no summary.json; stdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (
        out,
        serde_json::from_slice(&summary).expect("summary.json is JSON"),
        dir,
    )
}

#[test]
fn demo_flies_every_uav_to_its_goal_without_collisions() {
    let (out, summary, dir) = demo(&[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "demo failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let uavs = summary["uavs"].as_array().expect("uavs");
    assert_eq!(uavs.len(), 5);
    for u in uavs {
        assert_eq!(u["reached"], true, "{u}");
        assert_eq!(u["collisions"], 0, "{u}");
        assert!(u["time_s"].as_f64().expect("time_s") > 0.0);
        assert!(
            u["min_separation_m"].as_f64().expect("min_separation_m") > 1.0,
            "{u}"
        );
        assert_eq!(
            u["bridge_exit"], 0,
            "bridge exits cleanly after landing: {u}"
        );
    }
    assert!(stdout.contains("reached"), "prints the table");
    for name in ["trajectories.svg", "trajectories.png", "world.json"] {
        assert!(dir.path().join(name).exists(), "{name}");
    }
    // Each tlog holds both directions: PX4's heartbeat and the bridge's setpoints.
    for id in 1..=5 {
        let bytes = std::fs::read(dir.path().join(format!("vehicle-{id}.tlog"))).expect("tlog");
        let (frames, stats) = laei_link::tlog::read_tlog(&bytes);
        assert_eq!(stats.crc_errors, 0);
        assert!(
            frames
                .iter()
                .any(|(_, f)| f.header.component_id == 1
                    && matches!(f.msg, MavMessage::HEARTBEAT(_)))
        );
        assert!(frames.iter().any(|(_, f)| f.header.component_id == 191
            && matches!(f.msg, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))));
    }
    // …and pymavlink's mavlogdump reads them.
    let python = std::env::var("LAEI_PYTHON")
        .unwrap_or_else(|_| format!("{}/.venv/bin/python", env!("CARGO_MANIFEST_DIR")));
    let dump = Command::new(python)
        .args([
            "-m",
            "pymavlink.tools.mavlogdump",
            "--types",
            "HEARTBEAT,SET_POSITION_TARGET_LOCAL_NED",
        ])
        .arg(dir.path().join("vehicle-1.tlog"))
        .output()
        .expect("run mavlogdump (./scripts/test.sh sets up .venv with pymavlink)");
    let text = String::from_utf8_lossy(&dump.stdout);
    assert!(
        dump.status.success(),
        "{}",
        String::from_utf8_lossy(&dump.stderr)
    );
    assert!(
        text.contains("HEARTBEAT {type : 2, autopilot : 12"),
        "PX4's heartbeat in the dump"
    );
    assert!(
        text.contains("SET_POSITION_TARGET_LOCAL_NED"),
        "the bridge's setpoints in the dump"
    );
}

#[test]
fn a_uav_killed_mid_mission_is_avoided_and_the_others_finish() {
    let (out, summary, _dir) = demo(&["--kill-uav", "3", "--at", "12"]);
    assert!(
        out.status.success(),
        "demo failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["collisions"], 0, "{u}");
        if u["id"] == 3 {
            assert_eq!(u["killed"], true);
        } else {
            assert_eq!(u["reached"], true, "{u}");
        }
    }
}

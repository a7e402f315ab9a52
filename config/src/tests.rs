use super::*;
use std::path::PathBuf;

mod checks;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// The fixture files whose names start with `prefix`, as (name, path).
fn fixtures(prefix: &str) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, PathBuf)> = std::fs::read_dir(fixture(""))
        .expect("fixtures dir")
        .map(|e| e.expect("entry").path())
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.to_string();
            name.starts_with(prefix).then_some((name, p))
        })
        .collect();
    out.sort();
    out
}

#[test]
fn every_valid_fixture_loads() {
    for (name, path) in fixtures("valid-") {
        Fleet::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn the_shipped_fleet_is_the_example_fixture_and_loads() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml");
    let fleet = Fleet::load(&root).expect("fleet.toml");
    assert_eq!(fleet.uavs.len(), 5);
    assert_eq!(fleet.obstacles.len(), 8);
    let shipped = std::fs::read_to_string(&root).expect("read");
    let fixture_text = std::fs::read_to_string(fixture("valid-example.toml")).expect("read");
    assert_eq!(
        shipped, fixture_text,
        "keep config/tests/fixtures/valid-example.toml a copy of fleet.toml"
    );
}

/// An error and its sources, as `anyhow` prints them with `{:#}`: "a: b: c".
fn chain(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

#[test]
fn every_invalid_fixture_is_refused_naming_the_field() {
    let expect: [(&str, &[&str]); 26] = [
        ("invalid-unknown-field.toml", &["goal_raduis"]),
        ("invalid-nan.toml", &["guidance.v_max = NaN"]),
        (
            "invalid-duplicate-id.toml",
            &["uav[id=1].id", "1st and the 2nd"],
        ),
        (
            "invalid-duplicate-port.toml",
            &["uav[id=2].px4", "uav[id=1]"],
        ),
        ("invalid-slow-setpoints.toml", &["control.setpoint_rate_hz"]),
        ("invalid-bad-link.toml", &["uav[id=1].px4", "udp-in"]),
        ("invalid-goal-in-obstacle.toml", &["uav[id=1].goal"]),
        ("invalid-goal-in-margin.toml", &["alpha_safe"]),
        ("invalid-negative-scale.toml", &["scale_m"]),
        ("invalid-truncated.toml", &["invalid-truncated.toml"]),
        (
            "invalid-toml-syntax.toml",
            &["invalid-toml-syntax.toml", "line 26"],
        ),
        ("invalid-controller.toml", &["magic"]),
        ("invalid-empty-model.toml", &["policy.model"]),
        (
            "invalid-mothership-sysid.toml",
            &["mothership.primary_sysid", "uav[id=3]"],
        ),
        ("invalid-mothership-admin.toml", &["mothership.admin"]),
        (
            "invalid-mothership-timeout.toml",
            &["mothership.state_timeout_s"],
        ),
        ("invalid-velocity-lag.toml", &["control.velocity_lag_s"]),
        ("invalid-mute-stream.toml", &["px4.mute_streams[1]"]),
        ("invalid-mute-needed-stream.toml", &["px4.mute_streams[0]"]),
        ("invalid-arm-attempts.toml", &["px4.arm_attempts"]),
        ("invalid-offboard-loss.toml", &["px4.offboard_loss_s"]),
        ("invalid-clock-window.toml", &["swarm.clock_window_s"]),
        (
            "invalid-duplicate-goal.toml",
            &["uav[id=4].goal = [1.2, 0.5]", "uav[id=1].goal [1.2, 0.5]"],
        ),
        (
            "invalid-eta-bounds.toml",
            &["guidance.v_max = 1e308: must be in [0.05, 1] (the swarm link's bounds)"],
        ),
        (
            "invalid-control-rate.toml",
            &["control.rate_hz = 1000: must be in (2.083, 50] Hz"],
        ),
        (
            "invalid-uav-named-by-id.toml",
            &["uav[id=3].goal = [1.2, -1.6]: is outside mission.bounds"],
        ),
    ];
    let mut seen = 0;
    for (name, path) in fixtures("invalid-") {
        let (_, needles) = expect
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("add {name} to the table"));
        let err = Fleet::load(&path).expect_err(&name);
        let text = chain(&err);
        for needle in *needles {
            assert!(
                text.contains(needle),
                "{name}: {text:?} should name {needle}"
            );
        }
        // UAVs are named by their id, never by their index in the file.
        for (at, _) in text.match_indices("uav[") {
            assert!(
                text[at..].starts_with("uav[id="),
                "{name}: {text:?} names a UAV by index"
            );
        }
        seen += 1;
    }
    assert_eq!(seen, expect.len());
}

#[test]
fn transform_puts_each_uav_home_at_its_local_origin() {
    let fleet = Fleet::load(&fixture("valid-example.toml")).expect("load");
    for (i, u) in fleet.uavs.iter().enumerate() {
        let t = fleet.transform_for(i).expect("transform");
        let home = t.to_ned(u.start());
        assert!(home.north.abs() < 1e-9 && home.east.abs() < 1e-9);
        assert_eq!(home.down, -5.0);
    }
}

#[test]
fn serialises_back_to_an_equal_fleet() {
    let fleet = Fleet::load(&fixture("valid-example.toml")).expect("load");
    let again = Fleet::from_toml(&fleet.to_toml(), "round trip").expect("reparse");
    assert_eq!(fleet, again);
}

/// The example fleet with one `key = old` line changed to `key = new`.
fn example_with(key: &str, old: &str, new: &str) -> String {
    let text = std::fs::read_to_string(fixture("valid-example.toml")).expect("read");
    let line = format!("\n{key} = {old}");
    assert!(text.contains(&line), "{key} = {old} not in the example");
    text.replacen(&line, &format!("\n{key} = {new}"), 1)
}

/// Found with the `fleet_toml` fuzz target (docs/fuzzing.md), which builds and ticks every
/// validated UAV's bridge: these fleets used to validate, then the bridge panicked turning the
/// time into a `Duration` ("cannot convert float seconds to Duration: value is either too big
/// or NaN"), or could not build UAV 2's transform at all.
#[test]
fn times_rates_and_layers_that_the_bridge_cannot_use_are_refused() {
    for (key, old, new, field) in [
        (
            "heartbeat_timeout_s",
            "3.0",
            "1e20",
            "px4.heartbeat_timeout_s",
        ),
        ("rate_hz", "10.0", "1e-300", "control.rate_hz"),
        ("tau_comm", "2.0", "1e300", "guidance.tau_comm"),
        ("timeout_s", "150.0", "1e30", "mission.timeout_s"),
        (
            "setpoint_rate_hz",
            "50.0",
            "1e12",
            "control.setpoint_rate_hz",
        ),
        ("heartbeat_hz", "5.0", "1e-9", "mothership.heartbeat_hz"),
        ("layer_step_m", "0.0", "-10.0", "layer_step_m"),
        (
            "position_timeout_s",
            "0.5",
            "0.04",
            "px4.position_timeout_s",
        ),
    ] {
        let text = example_with(key, old, new);
        let err = Fleet::from_toml(&text, "fuzz.toml")
            .expect_err(&format!("{key} = {new} must be refused"))
            .to_string();
        assert!(err.contains(field), "{key} = {new}: {err}");
    }
    // The limits themselves are fine, and so is a hold of zero. (A control rate of 1000 Hz is
    // not: it is above the setpoint rate, `control_rate_must_be_one_the_loop_runs`.)
    for (key, old, new) in [
        ("timeout_s", "150.0", "1e6"),
        ("setpoint_rate_hz", "50.0", "1000.0"),
        ("hold_s", "2.0", "0.0"),
        ("layer_step_m", "0.0", "-1.0"),
    ] {
        Fleet::from_toml(&example_with(key, old, new), "ok.toml")
            .unwrap_or_else(|e| panic!("{key} = {new}: {e}"));
    }
}

#[test]
fn mission_hash_ignores_local_wiring_and_sees_the_mission() {
    let fleet = Fleet::load(&fixture("valid-example.toml")).expect("load");
    let h = fleet.mission_hash();
    assert_ne!(h, 0);
    let mut local = fleet.clone();
    local.uavs[0].px4 = "serial:/dev/ttyTHS1:921600".into();
    local.swarm.endpoints = vec!["10.0.0.255:15500".into()];
    local.mothership.admin = "0.0.0.0:8750".into();
    local.policy.model = "/opt/laei/models/laei".into();
    assert_eq!(local.mission_hash(), h, "local wiring is not the mission");
    let mut moved = fleet.clone();
    moved.uavs[2].goal[0] += 0.01;
    assert_ne!(moved.mission_hash(), h, "a moved goal is another mission");
    let mut tuned = fleet;
    tuned.guidance.alpha_safe += 0.01;
    assert_ne!(tuned.mission_hash(), h);
}

#[test]
fn the_admin_token_is_read_beside_the_fleet_file_or_its_absence_named() {
    let dir = tempfile::tempdir().expect("tmp");
    let fleet_path = dir.path().join("fleet.toml");
    let mut fleet = Fleet::load(&fixture("valid-example.toml")).expect("fixture");
    fleet.mothership.admin_token_file = String::new();
    assert_eq!(fleet.admin_token(&fleet_path).expect("none named"), None);
    fleet.mothership.admin_token_file = "admin.token".into();
    let err = fleet.admin_token(&fleet_path).expect_err("missing");
    let msg = chain(&err);
    assert!(
        msg.contains("mothership.admin_token_file") && msg.contains("does not exist"),
        "{msg}"
    );
    std::fs::write(dir.path().join("admin.token"), "  s3cret\n").expect("write");
    assert_eq!(
        fleet.admin_token(&fleet_path).expect("read"),
        Some("s3cret".to_string())
    );
}

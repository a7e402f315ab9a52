use super::*;
use std::path::PathBuf;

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

#[test]
fn every_invalid_fixture_is_refused_naming_the_field() {
    let expect = [
        ("invalid-unknown-field.toml", "goal_raduis"),
        ("invalid-nan.toml", "guidance.v_max"),
        ("invalid-duplicate-id.toml", "uav[1].id"),
        ("invalid-duplicate-port.toml", "uav[1].px4"),
        ("invalid-slow-setpoints.toml", "control.setpoint_rate_hz"),
        ("invalid-bad-link.toml", "uav[0].px4"),
        ("invalid-goal-in-obstacle.toml", "uav[0].goal"),
        ("invalid-goal-in-margin.toml", "alpha_safe"),
        ("invalid-negative-scale.toml", "scale_m"),
        ("invalid-truncated.toml", "invalid-truncated.toml"),
        ("invalid-controller.toml", "magic"),
        ("invalid-empty-model.toml", "policy.model"),
        ("invalid-mothership-sysid.toml", "mothership.primary_sysid"),
        ("invalid-mothership-admin.toml", "mothership.admin"),
        (
            "invalid-mothership-timeout.toml",
            "mothership.state_timeout_s",
        ),
    ];
    let mut seen = 0;
    for (name, path) in fixtures("invalid-") {
        let (_, needle) = expect
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("add {name} to the table"));
        let err = Fleet::load(&path).expect_err(&name);
        let text = format!("{err}");
        assert!(
            text.contains(needle),
            "{name}: {text:?} should name {needle}"
        );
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

//! The checks of `checks.rs` (issue 20).

use super::{chain, example_with, fixture};
use crate::checks::guidance_within_link_bounds;
use crate::*;
use std::path::Path;

fn refused(text: &str) -> String {
    chain(&Fleet::from_toml(text, "test.toml").expect_err("must be refused"))
}

#[test]
fn the_bench_peer_fleet_loads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-peer.toml");
    let fleet = Fleet::load(&path).unwrap_or_else(|e| panic!("{}", chain(&e)));
    assert_eq!(fleet.uavs.len(), 3);
}

#[test]
fn two_uavs_sent_to_one_goal_are_refused_naming_both_by_id() {
    let text = std::fs::read_to_string(fixture("invalid-duplicate-goal.toml")).expect("read");
    let err = refused(&text);
    assert_eq!(
        err,
        "uav[id=4].goal = [1.2, 0.5]: is the same goal as uav[id=1].goal [1.2, 0.5], closer than \
         guidance.alpha_safe (0.15): both UAVs cannot hold goals nearer than the distance they \
         keep apart, and the mission would time out"
    );
    // Nearer than α_safe = 0.15 is the same goal; 0.2 apart is two.
    let near = example_with("goal", "[1.2, -0.5]", "[1.2, -0.9]");
    let err = refused(&near);
    assert!(
        err.starts_with("uav[id=4].goal = [1.2, -0.9]: is 0.100 from uav[id=3].goal [1.2, -1.0]"),
        "{err}"
    );
    let apart = example_with("goal", "[1.2, -0.5]", "[1.2, -0.8]");
    Fleet::from_toml(&apart, "apart.toml").unwrap_or_else(|e| panic!("{}", chain(&e)));
}

#[test]
fn guidance_outside_the_swarm_links_bounds_is_refused_naming_field_and_value() {
    let g = Guidance::default();
    guidance_within_link_bounds(&g).expect("defaults");
    for (i, name) in Guidance::NAMES.iter().enumerate() {
        let (lo, hi) = (Guidance::MIN.to_array()[i], Guidance::MAX.to_array()[i]);
        for bad in [lo - 0.01, hi + 0.01, f64::NAN, f64::INFINITY, 1e308] {
            let mut a = g.to_array();
            a[i] = bad;
            let e = from_array(a);
            let err = guidance_within_link_bounds(&e)
                .expect_err(&format!("{name} = {bad}"))
                .to_string();
            assert!(
                err.starts_with(&format!("guidance.{name} = ")),
                "{name} = {bad}: {err}"
            );
            assert!(
                err.contains(&format!(
                    "must be in [{lo}, {hi}] (the swarm link's bounds)"
                )),
                "{err}"
            );
        }
    }
    // The file's own example, and NaN named as such.
    let err = refused(&example_with("v_max", "0.3             # 3 m/s", "1e308"));
    assert_eq!(
        err,
        "guidance.v_max = 1e308: must be in [0.05, 1] (the swarm link's bounds)"
    );
    let err = refused(&example_with("tau_comm", "2.0", "nan"));
    assert!(
        err.starts_with("guidance.tau_comm = NaN: must be in [0.5, 10]"),
        "{err}"
    );
}

fn from_array(a: [f64; 6]) -> Guidance {
    Guidance {
        alpha_safe: a[0],
        alpha_avoid: a[1],
        v_max: a[2],
        tau_comm: a[3],
        tau_reassign: a[4],
        rho_recover: a[5],
    }
}

#[test]
fn guidance_at_the_bounds_is_accepted_as_far_as_the_links_f32_carries_it() {
    // Bounds an f32 holds exactly, or rounds inwards, are accepted.
    for (name, v) in [
        ("alpha_safe", 0.05),
        ("alpha_avoid", 0.0),
        ("alpha_avoid", 5.0),
        ("v_max", 0.05),
        ("v_max", 1.0),
        ("tau_comm", 0.5),
        ("tau_comm", 10.0),
        ("tau_reassign", 0.5),
        ("rho_recover", 0.0),
        ("rho_recover", 1.0),
    ] {
        let i = Guidance::NAMES
            .iter()
            .position(|n| *n == name)
            .expect("name");
        let mut a = Guidance::default().to_array();
        a[i] = v;
        guidance_within_link_bounds(&from_array(a)).unwrap_or_else(|e| panic!("{name} = {v}: {e}"));
    }
    // 0.6 and 0.005 too: as f32 they are 0.6000000238… and 0.00499999…, and the bridges'
    // `Guidance::check_bounds` compares at the link's f32 precision, so it takes them.
    for (name, v) in [("alpha_safe", 0.6), ("tau_reassign", 0.005)] {
        let i = Guidance::NAMES
            .iter()
            .position(|n| *n == name)
            .expect("name");
        let mut a = Guidance::default().to_array();
        a[i] = v;
        guidance_within_link_bounds(&from_array(a)).unwrap_or_else(|e| panic!("{name} = {v}: {e}"));
        let sent = laei_like_wire(from_array(a));
        assert!(sent.check_bounds().is_ok(), "the bridge takes {name} = {v}");
    }
    // Past the bound at f32 precision: refused on both sides.
    let mut a = Guidance::default().to_array();
    a[0] = 0.6001;
    assert!(guidance_within_link_bounds(&from_array(a)).is_err());
    assert!(laei_like_wire(from_array(a)).check_bounds().is_err());
}

/// What `laei_proto::eta` does to η: f64 → f32 on the wire → f64 (proto depends on config, so
/// config's tests cannot call it).
fn laei_like_wire(g: Guidance) -> Guidance {
    let a = g.to_array().map(|v| f64::from(v as f32));
    from_array(a)
}

#[test]
fn control_rate_must_be_one_the_loop_runs() {
    let line = "[control]\nrate_hz";
    let with_rate = |hz: &str| example_with(line, "10.0", hz);
    let err = refused(&with_rate("1000.0"));
    assert_eq!(
        err,
        "control.rate_hz = 1000: must be in (2.083, 50] Hz: at most control.setpoint_rate_hz, \
         since the bridge takes at most one control step per setpoint tick; a faster rate would \
         never be flown"
    );
    let err = refused(&with_rate("2.0"));
    assert!(
        err.starts_with("control.rate_hz = 2: must be in (2.083, 50] Hz: a control period plus a setpoint tick must be shorter than control.stall_s (0.5 s)"),
        "{err}"
    );
    let err = refused(&with_rate("15.0"));
    assert!(
        err.contains("divide control.setpoint_rate_hz (50 Hz) evenly") && err.contains("12.500 Hz"),
        "{err}"
    );
    for ok in [
        "50.0",
        "25.0",
        "12.5",
        "5.0",
        "2.5",
        "16.666666666666668",
        "16.667",
    ] {
        Fleet::from_toml(&with_rate(ok), "ok.toml").unwrap_or_else(|e| panic!("{ok}: {e}"));
    }
    let err = refused(&example_with("stall_s", "0.5", "0.04"));
    assert!(
        err.starts_with("control.stall_s = 0.04: must be longer than two setpoint ticks"),
        "{err}"
    );
}

#[test]
fn the_rate_is_checked_against_the_policys_step() {
    check_rate_against_dt(10.0, 0.1).expect("10 Hz at dt = 0.1 s");
    check_rate_against_dt(10.09, 0.1).expect("within 1 %");
    check_rate_against_dt(9.91, 0.1).expect("within 1 %");
    for bad in [10.2, 9.8, 20.0, 5.0, f64::NAN, f64::INFINITY, 0.0, -10.0] {
        let err = check_rate_against_dt(bad, 0.1)
            .expect_err(&format!("rate_hz = {bad}"))
            .to_string();
        assert!(err.starts_with("control.rate_hz = "), "{bad}: {err}");
    }
    assert_eq!(
        check_rate_against_dt(20.0, 0.1)
            .expect_err("20 Hz")
            .to_string(),
        "control.rate_hz = 20: must be within 1 % of 10 Hz: the policy was trained with a step of \
         dt = 0.1 s"
    );
    for dt in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let err = check_rate_against_dt(10.0, dt)
            .expect_err(&format!("dt = {dt}"))
            .to_string();
        assert!(
            err.starts_with("metadata.json physics.dt = "),
            "{dt}: {err}"
        );
    }
    // The model's dt is VMAS seconds: with time_scale = 2 real seconds per VMAS second a 0.1 s
    // step is 0.2 s, flown at 5 Hz.
    let mut fleet = Fleet::load(&fixture("valid-example.toml")).expect("load");
    fleet
        .check_rate_against_policy(0.1)
        .expect("10 Hz, time_scale 1");
    fleet.transform.time_scale = 2.0;
    let err = fleet
        .check_rate_against_policy(0.1)
        .expect_err("10 Hz at time_scale 2")
        .to_string();
    assert!(
        err.contains("must be within 1 % of 5 Hz") && err.contains("time_scale = 2"),
        "{err}"
    );
    fleet.control.rate_hz = 5.0;
    fleet
        .check_rate_against_policy(0.1)
        .expect("5 Hz, time_scale 2");
}

#[test]
fn a_missing_key_file_is_named_with_its_resolved_path() {
    let path = fixture("files-missing-key.toml");
    let fleet = Fleet::load(&path).expect("validate reads no files");
    let err = fleet.check_files(&path).expect_err("no such key");
    let resolved = fixture("no-such-swarm.key");
    assert_eq!(
        err.to_string(),
        format!(
            "swarm.key_file = \"no-such-swarm.key\": {} does not exist",
            resolved.display()
        )
    );
    assert!(chain(&err).contains("No such file"), "{}", chain(&err));
    // The shipped fleet names no files.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml");
    let fleet = Fleet::load(&shipped).expect("fleet.toml");
    fleet.check_files(&shipped).expect("names no files");
}

#[test]
fn key_and_token_files_resolve_against_the_fleet_files_directory() {
    let dir = tempfile::tempdir().expect("tmp");
    let fleet_path = dir.path().join("fleet.toml");
    std::fs::create_dir(dir.path().join("keys")).expect("mkdir");
    std::fs::write(dir.path().join("keys/swarm.key"), "00").expect("write");
    let token = dir.path().join("admin.token");
    std::fs::write(&token, "secret").expect("write");
    let mut fleet = Fleet::load(&fixture("valid-example.toml")).expect("load");
    fleet.swarm.key_file = "keys/swarm.key".into();
    fleet.mothership.admin_token_file = token.display().to_string();
    fleet.check_files(&fleet_path).expect("both there");
    // Relative to the fleet file, not to the working directory.
    let elsewhere = tempfile::tempdir().expect("tmp");
    let err = fleet
        .check_files(&elsewhere.path().join("fleet.toml"))
        .expect_err("no keys/ there");
    assert!(
        err.to_string()
            .starts_with("swarm.key_file = \"keys/swarm.key\": ")
            && err.to_string().contains(
                &elsewhere
                    .path()
                    .join("keys/swarm.key")
                    .display()
                    .to_string()
            ),
        "{err}"
    );
    // A directory cannot be read as a token (root reads any file, so no chmod test).
    fleet.mothership.admin_token_file = "keys".into();
    let err = fleet.check_files(&fleet_path).expect_err("a directory");
    assert_eq!(
        err.to_string(),
        format!(
            "mothership.admin_token_file = \"keys\": {} cannot be read",
            dir.path().join("keys").display()
        )
    );
    fleet.mothership.admin_token_file = "missing.token".into();
    let err = fleet.check_files(&fleet_path).expect_err("missing");
    assert!(
        err.to_string()
            .starts_with("mothership.admin_token_file = \"missing.token\": ")
            && err.to_string().ends_with("missing.token does not exist"),
        "{err}"
    );
    assert_eq!(
        relative_to(&fleet_path, "/etc/laei/swarm.key"),
        Path::new("/etc/laei/swarm.key")
    );
    assert_eq!(
        relative_to(Path::new("fleet.toml"), "swarm.key"),
        Path::new("swarm.key")
    );
}

#[test]
fn a_toml_error_prints_the_parsers_message_once() {
    let path = fixture("invalid-toml-syntax.toml");
    let err = Fleet::load(&path).expect_err("syntax error");
    let toml_message = std::error::Error::source(&err)
        .expect("the parser's error is the source")
        .to_string();
    assert!(toml_message.contains("line 26"), "{toml_message}");
    let text = chain(&err);
    assert_eq!(text.matches(toml_message.as_str()).count(), 1, "{text}");
    assert_eq!(
        text,
        format!("cannot parse {}: {toml_message}", path.display())
    );
    // The same for a connection string that does not parse.
    let err = Fleet::load(&fixture("invalid-bad-link.toml")).expect_err("bad link");
    let source = std::error::Error::source(&err).expect("source").to_string();
    assert_eq!(
        chain(&err).matches(source.as_str()).count(),
        1,
        "{}",
        chain(&err)
    );
}

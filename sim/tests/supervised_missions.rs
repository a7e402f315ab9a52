//! Missions with the supervisor in the loop (in process, virtual clock): failure detection,
//! recovery goals, and the survivors reaching them.

use laei_config::Fleet;
use laei_mothership::supervisor::SupervisorEvent;
use laei_policy::Model;
use laei_sim::{SimOptions, evaluate_against, fly};
use std::path::Path;
use std::time::Duration;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn fleet() -> Fleet {
    Fleet::load(&root().join("fleet.toml")).expect("fleet.toml")
}

fn run(policy: bool) {
    let f = fleet();
    let opts = SimOptions {
        policy: policy.then(|| Model::load_dir(&root().join("models/laei")).expect("model")),
        kill: Some((3, Duration::from_secs(10))),
        supervisor: true,
        ..Default::default()
    };
    let out = fly(&f, &opts).expect("fly");
    for (t, e) in &out.supervisor_events {
        eprintln!("{:.2} s: {e:?}", t.as_secs_f64());
    }
    let detected = out
        .supervisor_events
        .iter()
        .find(|(_, e)| matches!(e, SupervisorEvent::UavFailed { id: 3, .. }))
        .map(|(t, _)| *t)
        .expect("UAV 3 detected");
    // Its last state left at the kill (10 s); detection within 2 s of it.
    assert!(
        detected <= Duration::from_secs(12),
        "detected at {detected:?}"
    );
    assert!(
        out.supervisor_events
            .iter()
            .any(|(_, e)| matches!(e, SupervisorEvent::Recovery { operational, .. } if operational.len() == 4)),
        "a recovery for the four survivors"
    );
    let m = evaluate_against(&f, &out.report, &out.final_goals);
    for u in &m {
        eprintln!("{u:?}");
    }
    assert!(out.finished, "phases {:?}", out.phases);
    // The survivors' final goals are the recovery's, not the fleet file's.
    let fleet_goals: Vec<_> = f.uavs.iter().map(|u| u.goal()).collect();
    assert!(
        out.final_goals
            .iter()
            .zip(&fleet_goals)
            .any(|(a, b)| a.distance(*b) > 1e-3)
    );
    assert!(
        m.iter()
            .all(|u| u.collisions == 0 && (u.reached || u.id == 3)),
        "{m:#?}"
    );
}

#[test]
fn uav_killed_mid_mission_is_detected_and_survivors_reach_recovery_goals_policy() {
    run(true);
}

#[test]
fn uav_killed_mid_mission_is_detected_and_survivors_reach_recovery_goals_fallback() {
    run(false);
}

//! Whole missions in-process: bridge cores flying the mock world on a virtual clock.

use laei_config::Fleet;
use laei_sim::{SimOptions, evaluate, fly};
use std::time::Duration;

fn fleet() -> Fleet {
    Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
        .expect("fleet.toml")
}

#[test]
fn canonical_mission_in_process() {
    let f = fleet();
    let out = fly(&f, &SimOptions::default()).expect("fly");
    let m = evaluate(&f, &out.report);
    for u in &m {
        eprintln!("{u:?}");
    }
    assert!(
        out.finished,
        "phases {:?} after {:?}",
        out.phases, out.sim_time
    );
    assert!(m.iter().all(|u| u.reached && u.collisions == 0), "{m:#?}");
    let min_sep = m
        .iter()
        .filter_map(|u| u.min_separation_m)
        .fold(f64::INFINITY, f64::min);
    assert!(min_sep > 1.2, "min separation {min_sep:.2} m");
}

#[test]
fn killed_uav_is_avoided_in_process() {
    let f = fleet();
    let out = fly(
        &f,
        &SimOptions {
            kill: Some((3, Duration::from_secs(12))),
            ..Default::default()
        },
    )
    .expect("fly");
    let m = evaluate(&f, &out.report);
    for u in &m {
        eprintln!("{u:?}");
    }
    assert!(out.finished, "phases {:?}", out.phases);
    assert!(
        m.iter()
            .all(|u| u.collisions == 0 && (u.reached || u.id == 3)),
        "{m:#?}"
    );
    assert!(m.iter().any(|u| u.id == 3 && u.killed));
}

/// 20 random scenarios of the canonical kind (5 UAVs, 8 obstacles), flown by the fallback
/// autonomy through the mock world: every UAV at its goal and 0 collisions in at least 19.
#[test]
fn random_scenarios_in_process() {
    let base = fleet();
    let mut good = 0;
    for seed in 1..=20 {
        let f = laei_sim::random_fleet::random_fleet(&base, seed);
        let out = fly(&f, &SimOptions::default()).expect("fly");
        let m = evaluate(&f, &out.report);
        let ok = out.finished && m.iter().all(|u| u.reached && u.collisions == 0);
        let sep = m
            .iter()
            .filter_map(|u| u.min_separation_m)
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "seed {seed}: ok {ok} min sep {sep:.2} m, {:?}",
            out.sim_time
        );
        good += usize::from(ok);
    }
    assert!(good >= 19, "{good}/20 random scenarios flown cleanly");
}

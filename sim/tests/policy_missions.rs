//! Whole missions flown by the shipped learned policy, in process, through the mock world.

use laei_config::Fleet;
use laei_policy::Model;
use laei_sim::compare;
use laei_sim::{SimOptions, SimOutcome, UavMetrics, evaluate, fly};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn fleet() -> Fleet {
    Fleet::load(&root().join("fleet.toml")).expect("fleet.toml")
}

fn policy() -> Model {
    Model::load_dir(&root().join("models/laei")).expect("models/laei")
}

/// Flies `f` with `policy` (and `kill`), printing each UAV's metrics and the stall escape's
/// steps, and checks that every bridge that was not killed landed.
fn fly_checked(
    f: &Fleet,
    policy: Model,
    kill: Option<(u32, std::time::Duration)>,
) -> (SimOutcome, Vec<UavMetrics>) {
    let opts = SimOptions {
        policy: Some(policy),
        kill,
        ..Default::default()
    };
    let out = fly(f, &opts).expect("fly");
    let m = evaluate(f, &out.report);
    for u in &m {
        eprintln!("{u:?}");
    }
    eprintln!("escape steps per UAV: {:?}", out.escape_steps);
    assert!(
        out.finished,
        "phases {:?} after {:?}",
        out.phases, out.sim_time
    );
    (out, m)
}

#[test]
fn canonical_mission_flown_by_the_policy() {
    let (_, m) = fly_checked(&fleet(), policy(), None);
    assert!(m.iter().all(|u| u.reached && u.collisions == 0), "{m:#?}");
}

#[test]
fn killed_uav_is_avoided_by_the_policy() {
    let kill = Some((3, std::time::Duration::from_secs(12)));
    let (_, m) = fly_checked(&fleet(), policy(), kill);
    assert!(
        m.iter()
            .all(|u| u.collisions == 0 && (u.reached || u.id == 3)),
        "{m:#?}"
    );
}

/// A learned controller that never moves (`still.onnx`: every action zero) stalls every UAV at
/// once; the bridge's stall escape (`laei_bridge::escape`) hands each to the navigator until it
/// is closer, again and again, and without a mothership every UAV still reaches its goal.
#[test]
fn a_policy_that_never_moves_is_flown_out_by_the_stall_escape() {
    let still = laei_policy::Policy::load(
        &root().join("policy/tests/fixtures/still.onnx"),
        &root().join("models/laei/metadata.json"),
    )
    .expect("still.onnx")
    .model();
    let (out, m) = fly_checked(&fleet(), still, None);
    assert!(m.iter().all(|u| u.reached && u.collisions == 0), "{m:#?}");
    assert!(
        out.escape_steps.iter().all(|&n| n > 0),
        "{:?}",
        out.escape_steps
    );
}

/// The bar: 20 random scenarios of the canonical kind, every UAV at its goal, and 0
/// collisions in at least 19; the table beside the fallback controller is printed.
#[test]
fn random_scenarios_flown_by_the_policy() {
    let base = fleet();
    let p = policy();
    let mut runs = Vec::new();
    for seed in 1..=20 {
        let f = laei_sim::random_fleet::random_fleet(&base, seed);
        for (name, policy) in [("policy", Some(p.clone())), ("fallback", None)] {
            let opts = SimOptions {
                policy,
                ..Default::default()
            };
            let r = compare::run(&f, Some(seed), name, &opts).expect("fly");
            eprintln!(
                "seed {seed} {name}: {}/{} goals, {} collisions, {:?} s",
                r.reached, r.uavs, r.collisions, r.completion_s
            );
            runs.push(r);
        }
    }
    eprintln!("{}", compare::markdown(&compare::totals(&runs)));
    let policy_runs: Vec<_> = runs.iter().filter(|r| r.controller == "policy").collect();
    let all_reached = policy_runs.iter().filter(|r| r.all_reached).count();
    let clean = policy_runs.iter().filter(|r| r.clean()).count();
    assert_eq!(all_reached, 20, "every UAV at its goal in every scenario");
    assert!(clean >= 19, "{clean}/20 scenarios with 0 collisions");
}

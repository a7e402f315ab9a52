//! Every Table 2 method flies a small open map to its goals, and the episode metrics mean what
//! they say.

use laei_config::Fleet;
use laei_policy::{Model, Policy};
use laei_sim::episode::{self, EpisodeOptions, Scenario};
use laei_sim::methods::astar::AStar;
use laei_sim::methods::gwo::Gwo;
use laei_sim::methods::learned::Learned;
use laei_sim::methods::orca::Orca;
use laei_sim::methods::{Method, View};
use laei_transforms::{VmasPos, VmasVel};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn model(name: &str) -> Model {
    Policy::load_dir(&root().join("models").join(name))
        .expect("model")
        .model()
}

/// Three UAVs, no obstacles, goals 2 units east of their starts, lanes 0.5 apart.
fn open_map() -> Scenario {
    let mut f = Fleet::load(&root().join("fleet.toml")).expect("fleet.toml");
    f.obstacles.clear();
    f.uavs.truncate(3);
    for (k, u) in f.uavs.iter_mut().enumerate() {
        let y = -0.5 + 0.5 * k as f64;
        u.start = [-1.0, y];
        u.goal = [1.0, y];
    }
    f.validate().expect("valid");
    Scenario::new(f, None, model("laei").metadata().physics)
}

fn check(m: &mut dyn Method) {
    let scn = open_map();
    let ep = episode::run(&scn, m, &EpisodeOptions::default()).expect("run");
    assert!(
        ep.completed,
        "{}: not completed in {} steps",
        ep.method, ep.steps
    );
    assert_eq!(ep.collisions(), 0, "{}", ep.method);
    // 2 units at v_max 0.3 take ≥ 67 steps; a direct flight well under 200.
    assert!(
        ep.steps >= 60 && ep.steps < 200,
        "{}: {} steps",
        ep.method,
        ep.steps
    );
    assert!(
        ep.coverage > 3.0 * 2.0 * 2.0 * 0.1 * 0.9,
        "{}: {}",
        ep.method,
        ep.coverage
    );
    for t in &ep.tracks {
        let end = t.positions.last().expect("positions");
        let goal = VmasPos::new(t.goal[0], t.goal[1]);
        assert!(
            VmasPos::new(end[0], end[1]).distance(goal) < 0.05,
            "{}",
            ep.method
        );
    }
}

#[test]
fn astar_reaches_goals_in_an_open_map() {
    check(&mut AStar::new());
}

#[test]
fn information_gain_astar_reaches_goals_in_an_open_map() {
    check(&mut AStar::information_gain(0.1));
}

#[test]
fn orca_reaches_goals_in_an_open_map() {
    check(&mut Orca::new());
}

#[test]
fn gwo_reaches_goals_in_an_open_map() {
    check(&mut Gwo::new());
}

#[test]
fn ppo_reaches_goals_in_an_open_map() {
    check(&mut Learned::ppo(model("ppo")));
}

#[test]
fn laei_reaches_goals_in_an_open_map() {
    check(&mut Learned::laei(model("laei")));
}

/// `laei eval`'s LAEI escapes a stall as the bridge does: with a policy that never moves
/// (`still.onnx`, every action zero) the navigator flies each UAV out, again and again, and the
/// open map is still completed without a collision (slower than a flying policy: each escape waits
/// out `laei_bridge::escape::ESCAPE_AFTER_S` first).
#[test]
fn laei_with_a_policy_that_never_moves_completes_by_the_stall_escape() {
    let still = Policy::load(
        &root().join("policy/tests/fixtures/still.onnx"),
        &root().join("models/laei/metadata.json"),
    )
    .expect("still.onnx")
    .model();
    let mut laei = Learned::laei(still);
    let ep = episode::run(
        &open_map(),
        &mut laei,
        &EpisodeOptions {
            max_steps: 1500,
            ..Default::default()
        },
    )
    .expect("run");
    assert!(ep.completed, "not completed in {} steps", ep.steps);
    assert_eq!(ep.collisions(), 0);
    assert!(
        laei.notes().iter().any(|n| n.starts_with("stall escape")),
        "{:?}",
        laei.notes()
    );
}

/// Commands a fixed velocity for everyone.
#[derive(Debug)]
struct Constant(VmasVel, Vec<VmasPos>);

impl Method for Constant {
    fn name(&self) -> &str {
        "constant"
    }
    fn reset(&mut self, scn: &Scenario) -> Result<(), laei_sim::SimError> {
        self.1 = scn.goals();
        Ok(())
    }
    fn command(&mut self, _: &View<'_>, out: &mut [VmasVel]) -> Result<(), laei_sim::SimError> {
        out.fill(self.0);
        Ok(())
    }
    fn goals(&self) -> Vec<VmasPos> {
        self.1.clone()
    }
}

#[test]
fn head_on_uavs_collide_once_and_a_lost_uav_stays_put() {
    let mut scn = open_map();
    scn.fleet.uavs.truncate(2);
    scn.fleet.uavs[0].start = [-0.5, 0.0];
    scn.fleet.uavs[0].goal = [0.5, 0.0];
    scn.fleet.uavs[1].start = [0.5, 0.0];
    scn.fleet.uavs[1].goal = [-0.5, 0.0];
    // UAV 2 is lost at once and hovers at (0.5, 0); UAV 1 flies east through it.
    let opts = EpisodeOptions {
        max_steps: 60,
        failure: Some((1, 0)),
        ..EpisodeOptions::default()
    };
    let ep = episode::run(&scn, &mut Constant(VmasVel::new(0.3, 0.0), vec![]), &opts).expect("run");
    assert!(!ep.completed);
    assert_eq!(ep.steps, 60);
    // It runs into the hovering one, is pushed back by the contact force and runs in again.
    assert!(ep.collisions_uav >= 1);
    assert_eq!(ep.collisions_obstacle, 0);
    let lost = &ep.tracks[1];
    assert_eq!(lost.failed_at, Some(0));
    assert!(
        lost.positions
            .iter()
            .all(|p| (p[0] - 0.5).abs() < 1e-9 && p[1].abs() < 1e-9)
    );
    assert!(ep.efficiency > 0.0 && (ep.efficiency - ep.coverage / 60.0).abs() < 1e-12);
}

#[test]
fn laei_recovers_a_lost_uav_and_ppo_does_not() {
    let scn = Scenario::new(
        Fleet::load(&root().join("fleet.toml")).expect("fleet.toml"),
        None,
        model("laei").metadata().physics,
    );
    let opts = EpisodeOptions {
        failure: Some((2, 40)),
        ..EpisodeOptions::default()
    };
    let mut laei = Learned::laei(model("laei"));
    let ep = episode::run(&scn, &mut laei, &opts).expect("run");
    let recovered = ep.supervisor_events.iter().any(|(t, e)| {
        matches!(
            e,
            laei_mothership::supervisor::SupervisorEvent::Recovery { .. }
        ) && *t > 4.0
            && *t < 6.5
    });
    assert!(recovered, "{:?}", ep.supervisor_events);
    assert!(ep.completed, "LAEI after the loss: {} steps", ep.steps);
    assert!(
        ep.goal_changes >= 4,
        "the four survivors got recovery goals"
    );
    let mut ppo = Learned::ppo(model("ppo"));
    let ep = episode::run(&scn, &mut ppo, &opts).expect("run");
    assert!(ep.supervisor_events.is_empty());
    assert_eq!(ep.goal_changes, 0);
}

#[test]
fn a_mission_through_the_mock_world_is_measured_like_an_in_process_one() {
    let fleet = Fleet::load(&root().join("fleet.toml")).expect("fleet.toml");
    let out = laei_sim::fly(
        &fleet,
        &laei_sim::SimOptions {
            policy: Some(model("laei")),
            supervisor: true,
            ..Default::default()
        },
    )
    .expect("fly");
    let ep = laei_sim::transfer::episode_from_report(
        "LAEI via mock",
        "canonical",
        &fleet,
        &out.report,
        &out.final_goals,
        0.1,
        0.1,
    );
    assert!(ep.completed, "{ep:?}");
    assert_eq!(ep.collisions(), 0);
    // Take-off and climb are not counted: a few seconds of flight, not the whole run.
    assert!(ep.steps > 70 && ep.steps < 400, "{}", ep.steps);
    assert!(f64::from(ep.steps) * 0.1 < out.sim_time.as_secs_f64());
    assert!(ep.coverage > 1.5 && ep.coverage < 5.0, "{}", ep.coverage);
    assert!((ep.efficiency - ep.coverage / f64::from(ep.steps)).abs() < 1e-12);
    assert_eq!(ep.tracks.len(), 5);
}

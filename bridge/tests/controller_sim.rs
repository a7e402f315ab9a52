//! The fallback controller and the safety filter flying the fleet in a kinematic simulation with
//! PX4-like acceleration limits: every UAV reaches its goal, none touches another or an obstacle.

use laei_bridge::controller::{CircleObstacle, ControlParams, Gains, Neighbor};
use laei_bridge::navigator::{Navigator, NeighborInfo};
use laei_bridge::safety::{SafetyLimits, filter};
use laei_config::Fleet;
use laei_transforms::{VmasPos, VmasVel};

struct Outcome {
    steps_to_all_goals: Option<usize>,
    min_sep: f64,
    min_obstacle_clearance: f64,
}

fn fly(
    starts: &[VmasPos],
    goals: &[VmasPos],
    obstacles: &[CircleObstacle],
    fleet: &Fleet,
) -> Outcome {
    let dt = 0.1;
    let a_max = 0.3; // 3 m/s² at 10 m per unit
    let g = &fleet.guidance;
    let m = &fleet.mission;
    let params = ControlParams {
        v_max: g.v_max,
        alpha_safe: g.alpha_safe,
        alpha_avoid: g.alpha_avoid,
        uav_radius: m.uav_radius,
        goal_radius: m.goal_radius,
    };
    let limits = SafetyLimits {
        v_max: g.v_max,
        alpha_safe: g.alpha_safe,
        bounds: m.bounds,
        uav_radius: m.uav_radius,
        brake_accel: fleet.control.brake_mps2 / fleet.transform.scale_m,
        reaction: fleet.control.reaction_s,
        lag: fleet.control.velocity_lag_s,
    };
    let gains = Gains::default();
    let mut navs: Vec<Navigator> = starts.iter().map(|_| Navigator::new(gains)).collect();
    let mut pos = starts.to_vec();
    let mut vel = vec![VmasVel::ZERO; pos.len()];
    let (mut min_sep, mut min_clear) = (f64::INFINITY, f64::INFINITY);
    for step in 0..1500 {
        let snapshot: Vec<Neighbor> = pos
            .iter()
            .zip(&vel)
            .map(|(p, v)| Neighbor { pos: *p, vel: *v })
            .collect();
        let mut cmds = Vec::new();
        for i in 0..pos.len() {
            let others: Vec<Neighbor> = snapshot
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, n)| *n)
                .collect();
            let infos: Vec<NeighborInfo> = snapshot
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(j, n)| NeighborInfo {
                    pos: n.pos,
                    vel: n.vel,
                    stationary: pos[j].distance(goals[j]) < m.goal_radius,
                })
                .collect();
            let raw = navs[i].command(
                step as f64 * dt,
                pos[i],
                vel[i],
                goals[i],
                &infos,
                obstacles,
                &params,
                m.bounds,
            );
            cmds.push(filter(pos[i], raw, &others, obstacles, &limits).0);
        }
        for i in 0..pos.len() {
            vel[i] = vel[i] + (cmds[i] - vel[i]).clamp_norm(a_max * dt);
            pos[i] = pos[i].advanced(vel[i], dt);
        }
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                min_sep = min_sep.min(pos[i].distance(pos[j]));
            }
            for o in obstacles {
                min_clear = min_clear.min(pos[i].distance(o.center) - o.radius);
            }
        }
        if pos
            .iter()
            .zip(goals)
            .all(|(p, g)| p.distance(*g) < m.goal_radius)
        {
            return Outcome {
                steps_to_all_goals: Some(step),
                min_sep,
                min_obstacle_clearance: min_clear,
            };
        }
    }
    Outcome {
        steps_to_all_goals: None,
        min_sep,
        min_obstacle_clearance: min_clear,
    }
}

fn fleet() -> Fleet {
    Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
        .expect("fleet.toml")
}

#[test]
fn canonical_mission_reaches_every_goal_without_contact() {
    let f = fleet();
    let starts: Vec<_> = f.uavs.iter().map(|u| u.start()).collect();
    let goals: Vec<_> = f.uavs.iter().map(|u| u.goal()).collect();
    let obstacles: Vec<_> = f
        .obstacles
        .iter()
        .map(|o| CircleObstacle {
            center: o.center(),
            radius: o.radius,
        })
        .collect();
    let out = fly(&starts, &goals, &obstacles, &f);
    eprintln!(
        "steps {:?} min_sep {:.3} min_clear {:.3}",
        out.steps_to_all_goals, out.min_sep, out.min_obstacle_clearance
    );
    assert!(
        out.steps_to_all_goals.is_some(),
        "not every UAV reached its goal"
    );
    assert!(
        out.min_sep > 2.0 * f.mission.uav_radius,
        "UAVs touched: {}",
        out.min_sep
    );
    assert!(
        out.min_obstacle_clearance > f.mission.uav_radius,
        "obstacle touched: {}",
        out.min_obstacle_clearance
    );
}

#[test]
fn random_scenarios_mostly_succeed() {
    use rand::{Rng, SeedableRng};
    let f = fleet();
    let mut ok = 0;
    let n = 20;
    for seed in 0..n {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut obstacles: Vec<CircleObstacle> = Vec::new();
        while obstacles.len() < 8 {
            let c = VmasPos::new(rng.gen_range(-0.8..0.8), rng.gen_range(-1.2..1.2));
            let r = rng.gen_range(0.06..0.14);
            if obstacles
                .iter()
                .all(|o| o.center.distance(c) > o.radius + r + 0.35)
            {
                obstacles.push(CircleObstacle {
                    center: c,
                    radius: r,
                });
            }
        }
        let mut starts: Vec<VmasPos> = Vec::new();
        let mut goals: Vec<VmasPos> = Vec::new();
        while starts.len() < 5 {
            let s = VmasPos::new(rng.gen_range(-1.35..-1.0), rng.gen_range(-1.3..1.3));
            let g = VmasPos::new(rng.gen_range(1.0..1.35), rng.gen_range(-1.3..1.3));
            if starts.iter().all(|p| p.distance(s) > 0.35)
                && goals.iter().all(|p| p.distance(g) > 0.35)
            {
                starts.push(s);
                goals.push(g);
            }
        }
        let out = fly(&starts, &goals, &obstacles, &f);
        let good = out.steps_to_all_goals.is_some()
            && out.min_sep > 2.0 * f.mission.uav_radius
            && out.min_obstacle_clearance > f.mission.uav_radius;
        eprintln!(
            "seed {seed}: steps {:?} sep {:.3} clear {:.3}",
            out.steps_to_all_goals, out.min_sep, out.min_obstacle_clearance
        );
        ok += usize::from(good);
    }
    assert!(ok >= 18, "{ok}/{n} random scenarios succeeded");
}

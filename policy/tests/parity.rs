//! Parity with the training side, on the golden files `training/` wrote next to each shipped
//! model: the Rust observation equals the Python one, tract's action equals onnxruntime's, and
//! the Rust dynamics follow VMAS's for 100 steps.

use laei_policy::dynamics::World;
use laei_policy::observation::{Body, Disc, OBS_DIM, ObservationBuilder};
use laei_policy::{Metadata, Policy};
use laei_transforms::{VmasPos, VmasVel};
use serde::Deserialize;
use std::path::{Path, PathBuf};

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

const MODELS: [&str; 2] = ["laei", "ppo"];

#[derive(Deserialize)]
struct GoldenObs {
    cases: Vec<ObsCase>,
}

#[derive(Deserialize)]
struct ObsCase {
    positions: Vec<[f64; 2]>,
    velocities: Vec<[f64; 2]>,
    goals: Vec<[f64; 2]>,
    obstacles: Vec<[f64; 3]>,
    eta: [f64; 6],
    obs: Vec<Vec<f64>>,
    obs_norm: Vec<Vec<f64>>,
    action: Vec<[f64; 2]>,
}

#[derive(Deserialize)]
struct State {
    positions: Vec<[f64; 2]>,
    velocities: Vec<[f64; 2]>,
}

#[derive(Deserialize)]
struct Initial {
    positions: Vec<[f64; 2]>,
    velocities: Vec<[f64; 2]>,
    obstacles: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct GoldenDynamics {
    initial: Initial,
    actions: Vec<Vec<[f64; 2]>>,
    states: Vec<State>,
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> T {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn bodies(pos: &[[f64; 2]], vel: &[[f64; 2]]) -> Vec<Body> {
    pos.iter()
        .zip(vel)
        .map(|(p, v)| Body {
            pos: VmasPos::new(p[0], p[1]),
            vel: VmasVel::new(v[0], v[1]),
        })
        .collect()
}

fn discs(obstacles: &[[f64; 3]]) -> Vec<Disc> {
    obstacles
        .iter()
        .map(|o| Disc {
            center: VmasPos::new(o[0], o[1]),
            radius: o[2],
        })
        .collect()
}

/// `|a − b| ≤ tol·max(1, |b|)`: absolute for the usual magnitudes, relative for the large
/// Collision Avoidance Vector values of close encounters.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[test]
fn rust_observation_equals_the_training_scenarios() {
    for name in MODELS {
        let dir = models().join(name);
        let meta = Metadata::load(&dir.join("metadata.json")).expect("metadata");
        let golden: GoldenObs = read(&dir.join("golden_obs.json"));
        assert!(
            golden.cases.len() >= 64,
            "{name}: {} cases",
            golden.cases.len()
        );
        let mut builder = ObservationBuilder::new(meta.obs_spec());
        let mut nonzero_cav = 0;
        let mut obs = [0.0; OBS_DIM];
        for (c, case) in golden.cases.iter().enumerate() {
            let all = bodies(&case.positions, &case.velocities);
            let obstacles = discs(&case.obstacles);
            for (i, me) in all.iter().enumerate() {
                let others: Vec<Body> = all
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, b)| *b)
                    .collect();
                let g = case.goals[i];
                builder.build(
                    *me,
                    VmasPos::new(g[0], g[1]),
                    &others,
                    &obstacles,
                    case.eta,
                    &mut obs,
                );
                let want = &case.obs[i];
                assert_eq!(want.len(), OBS_DIM);
                for (k, (a, b)) in obs.iter().zip(want).enumerate() {
                    assert!(
                        close(*a, *b, 1e-6),
                        "{name} case {c} agent {i} obs[{k}]: rust {a} python {b}"
                    );
                }
                if obs[42] != 0.0 || obs[43] != 0.0 {
                    nonzero_cav += 1;
                }
            }
        }
        assert!(nonzero_cav > 0, "{name}: no golden case exercises the CAV");
    }
}

#[test]
fn tract_action_equals_onnxruntimes() {
    for name in MODELS {
        let dir = models().join(name);
        let mut policy = Policy::load_dir(&dir).expect("policy");
        let golden: GoldenObs = read(&dir.join("golden_obs.json"));
        let mut x = vec![0.0f32; OBS_DIM];
        let mut batch = Vec::new();
        let mut want_all = Vec::new();
        for (c, case) in golden.cases.iter().enumerate() {
            for i in 0..case.obs.len() {
                // Rust normalisation of the raw observation equals Python's.
                policy.normalise(&case.obs[i], &mut x);
                for (k, (a, b)) in x.iter().zip(&case.obs_norm[i]).enumerate() {
                    assert!(
                        close(f64::from(*a), *b, 1e-5),
                        "{name} case {c} agent {i} obs_norm[{k}]: rust {a} python {b}"
                    );
                }
                let input: Vec<f32> = case.obs_norm[i].iter().map(|v| *v as f32).collect();
                let got = policy.infer_normalised(&input).expect("inference");
                let want = case.action[i];
                for k in 0..2 {
                    assert!(
                        (f64::from(got[k]) - want[k]).abs() <= 1e-5,
                        "{name} case {c} agent {i} action[{k}]: tract {} onnxruntime {}",
                        got[k],
                        want[k]
                    );
                }
                batch.extend_from_slice(&input);
                want_all.extend_from_slice(&got);
            }
        }
        // The batch plan gives what the single plan gave, for every row at once.
        let got = policy.infer_batch(&batch).expect("batch inference");
        assert_eq!(got.len(), want_all.len());
        for (a, b) in got.iter().zip(&want_all) {
            assert!((a - b).abs() <= 1e-5, "{name}: batch {a} single {b}");
        }
    }
}

#[test]
fn rust_dynamics_follow_vmas_for_100_steps() {
    for name in MODELS {
        let dir = models().join(name);
        let meta = Metadata::load(&dir.join("metadata.json")).expect("metadata");
        let golden: GoldenDynamics = read(&dir.join("golden_dynamics.json"));
        assert_eq!(golden.actions.len(), 100);
        assert_eq!(golden.states.len(), 100);
        let mut world = World::new(
            meta.physics,
            bodies(&golden.initial.positions, &golden.initial.velocities),
            discs(&golden.initial.obstacles),
        );
        let mut max_err: f64 = 0.0;
        for (t, (actions, state)) in golden.actions.iter().zip(&golden.states).enumerate() {
            world.step(actions);
            for (i, a) in world.agents.iter().enumerate() {
                let (p, v) = (state.positions[i], state.velocities[i]);
                for (got, want, what) in [
                    (a.pos.x, p[0], "x"),
                    (a.pos.y, p[1], "y"),
                    (a.vel.x, v[0], "vx"),
                    (a.vel.y, v[1], "vy"),
                ] {
                    let err = (got - want).abs();
                    max_err = max_err.max(err);
                    assert!(
                        err <= 1e-4,
                        "{name} step {t} agent {i} {what}: rust {got} vmas {want}"
                    );
                }
            }
        }
        eprintln!("{name}: max |rust − vmas| over 100 steps = {max_err:.2e}");
    }
}

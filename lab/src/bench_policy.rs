//! `laei bench` part 4: the learned policy per control step, for 1, 5 and 100 agents, with tract
//! and, on the same model and inputs, with onnxruntime (through the Python venv).
//!
//! A step is what the bridge does per control period for each agent: build the observation (all
//! other agents and the obstacles in view), normalise, infer (one plan with the batch fixed at 1
//! for one agent; one batched run for many), turn the force into a velocity setpoint and pass it
//! through the safety filter. Inference alone is timed too: that is what onnxruntime is compared on.

use anyhow::{Context, Result};
use laei_bridge::controller::{CircleObstacle, Neighbor};
use laei_bridge::safety::{self, SafetyLimits};
use laei_policy::Policy;
use laei_policy::dynamics::velocity_after_step;
use laei_policy::observation::{Body, Disc, OBS_DIM, ObservationBuilder};
use laei_transforms::{VmasPos, VmasVel};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct PolicyRow {
    pub agents: usize,
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub tract_p50_us: f64,
    pub tract_p99_us: f64,
    pub ort_p50_us: Option<f64>,
    pub ort_p99_us: Option<f64>,
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    crate::stats::percentile(v, p)
}

fn scene(n: usize, rng: &mut rand_chacha::ChaCha8Rng) -> (Vec<Body>, Vec<VmasPos>, Vec<Disc>) {
    // n agents on a jittered grid with spacing 0.4, eight obstacles among them.
    let side = (n as f64).sqrt().ceil() as usize;
    let bodies: Vec<Body> = (0..n)
        .map(|i| Body {
            pos: VmasPos::new(
                (i % side) as f64 * 0.4 + rng.gen_range(-0.05..0.05),
                (i / side) as f64 * 0.4 + rng.gen_range(-0.05..0.05),
            ),
            vel: VmasVel::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2)),
        })
        .collect();
    let goals = bodies
        .iter()
        .map(|b| VmasPos::new(b.pos.x + 1.0, b.pos.y + 0.5))
        .collect();
    let discs = (0..8)
        .map(|k| Disc {
            center: VmasPos::new(0.2 + 0.4 * k as f64, 0.2 + 0.17 * k as f64),
            radius: 0.1,
        })
        .collect();
    (bodies, goals, discs)
}

fn ort_times(model: &Path, iterations: usize) -> Option<serde_json::Value> {
    let python = std::env::var_os("LAEI_PYTHON")
        .map(PathBuf::from)
        .or_else(|| {
            ["training/.venv/bin/python", ".venv/bin/python"]
                .iter()
                .map(PathBuf::from)
                .find(|p| p.exists())
        })?;
    let out = std::process::Command::new(python)
        .arg("training/bench_ort.py")
        .arg(model)
        .args(["--batches", "1,5,100", "--iterations"])
        .arg(iterations.to_string())
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "onnxruntime timing failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

pub fn run(model_dir: &Path, iterations: usize) -> Result<(Vec<PolicyRow>, Option<String>)> {
    let mut policy = Policy::load_dir(model_dir)
        .with_context(|| format!("load the policy from {}", model_dir.display()))?;
    let physics = policy.metadata().physics;
    let mut builder = ObservationBuilder::new(policy.metadata().obs_spec());
    let limits = SafetyLimits {
        v_max: 0.3,
        alpha_safe: 0.15,
        bounds: [-10.0, -10.0, 10.0, 10.0],
        uav_radius: 0.05,
        brake_accel: 0.15,
        reaction: 0.3,
        lag: 0.4,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let ort = ort_times(&model_dir.join("policy.onnx"), iterations.min(5000));
    let mut rows = Vec::new();
    for n in [1usize, 5, 100] {
        let (bodies, goals, discs) = scene(n, &mut rng);
        let obstacles: Vec<CircleObstacle> = discs
            .iter()
            .map(|d| CircleObstacle {
                center: d.center,
                radius: d.radius,
            })
            .collect();
        let iters = if n == 100 {
            iterations / 20
        } else {
            iterations
        }
        .max(100);
        let mut obs = [0.0; OBS_DIM];
        let mut x = vec![0.0f32; n * OBS_DIM];
        let mut others: Vec<Body> = Vec::with_capacity(n);
        let mut neighbors: Vec<Neighbor> = Vec::with_capacity(n);
        let mut step_t = Vec::with_capacity(iters);
        let mut infer_t = Vec::with_capacity(iters);
        let mut sink = 0.0;
        for _ in 0..iters {
            let t0 = Instant::now();
            for (i, me) in bodies.iter().enumerate() {
                others.clear();
                others.extend(
                    bodies
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| *j != i)
                        .map(|(_, b)| *b),
                );
                builder.build(
                    *me,
                    goals[i],
                    &others,
                    &discs,
                    [0.15, 1.0, 0.3, 2.0, 0.05, 0.0],
                    &mut obs,
                );
                policy.normalise(&obs, &mut x[i * OBS_DIM..(i + 1) * OBS_DIM]);
            }
            let t1 = Instant::now();
            let actions: Vec<f32> = if n == 1 {
                policy.infer_normalised(&x)?.to_vec()
            } else {
                policy.infer_batch(&x)?
            };
            let t2 = Instant::now();
            for (i, me) in bodies.iter().enumerate() {
                let force = policy.force([actions[2 * i], actions[2 * i + 1]]);
                let v = velocity_after_step(&physics, me.vel, force);
                neighbors.clear();
                neighbors.extend(
                    bodies
                        .iter()
                        .enumerate()
                        .filter(|(j, b)| *j != i && b.pos.distance(me.pos) < 1.0)
                        .map(|(_, b)| Neighbor {
                            pos: b.pos,
                            vel: b.vel,
                        }),
                );
                let (safe, _) = safety::filter(me.pos, v, &neighbors, &obstacles, &limits);
                sink += safe.x;
            }
            let t3 = Instant::now();
            step_t.push((t3 - t0).as_secs_f64() * 1e6);
            infer_t.push((t2 - t1).as_secs_f64() * 1e6);
        }
        std::hint::black_box(sink);
        let ort_b = ort
            .as_ref()
            .and_then(|o| o.get("batches"))
            .and_then(|b| b.get(n.to_string()));
        rows.push(PolicyRow {
            agents: n,
            step_p50_us: pct(&mut step_t, 0.5),
            step_p99_us: pct(&mut step_t, 0.99),
            tract_p50_us: pct(&mut infer_t, 0.5),
            tract_p99_us: pct(&mut infer_t, 0.99),
            ort_p50_us: ort_b.and_then(|b| b.get("p50_us")).and_then(|v| v.as_f64()),
            ort_p99_us: ort_b.and_then(|b| b.get("p99_us")).and_then(|v| v.as_f64()),
        });
    }
    let version = ort
        .as_ref()
        .and_then(|o| o.get("onnxruntime"))
        .and_then(|v| v.as_str())
        .map(String::from);
    Ok((rows, version))
}

pub fn print(rows: &[PolicyRow], ort_version: Option<&str>) {
    let o = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.1}"));
    println!(
        "\n| agents | step p50 (µs) | step p99 (µs) | tract inference p50 / p99 (µs) | onnxruntime {} p50 / p99 (µs) | tract ÷ onnxruntime (p50) |",
        ort_version.unwrap_or("(not available)")
    );
    println!("| ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in rows {
        let ratio = r
            .ort_p50_us
            .map_or("n/a".to_string(), |o| format!("{:.2}", r.tract_p50_us / o));
        println!(
            "| {} | {:.1} | {:.1} | {:.1} / {:.1} | {} / {} | {} |",
            r.agents,
            r.step_p50_us,
            r.step_p99_us,
            r.tract_p50_us,
            r.tract_p99_us,
            o(r.ort_p50_us),
            o(r.ort_p99_us),
            ratio
        );
    }
    println!(
        "(step = observation + inference + force → setpoint + safety filter for every agent; target: \
         one agent's step p99 < 100 µs, tract no slower than onnxruntime)"
    );
}

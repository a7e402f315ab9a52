"""Export a training checkpoint to models/<name>/ (docs/policy-interface.md, "Files").

    training/.venv/bin/python training/export.py training/checkpoints/laei.pt [models/laei]

Writes policy.onnx, metadata.json, golden_obs.json, golden_dynamics.json, reward_curve.csv and
reward_curve.png. Also checks that onnxruntime reproduces the torch actor's mean to 1e-5.
"""
import csv
import json
import os
import subprocess
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

from laei_scenario import (ARENA, EPISODE_STEPS, GOAL_RADIUS, PHYSICS, REWARD,  # noqa: E402
                           make_env)
from mappo import OBS_CLIP, Actor  # noqa: E402
from obs_ref import (ACT_DIM, CAV_EPS, ETA_DEFAULT, ETA_FIELDS, ETA_RANGES, K_AGENTS,  # noqa: E402
                     K_OBSTACLES, LAYOUT, N_AGENTS, N_OBSTACLES, OBS_DIM, R_SENSE,
                     normalise_np, observations_np)


def export_onnx(actor, path):
    actor = actor.eval()
    dummy = torch.zeros(1, OBS_DIM)
    torch.onnx.export(actor, (dummy,), path, input_names=["obs"], output_names=["action"],
                      dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                      opset_version=17, dynamo=False)
    import onnx
    onnx.checker.check_model(onnx.load(path))


def ort_session(path):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def verify_onnx(actor, sess, n=4096, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, OBS_DIM, generator=g) * 3.0
    x = x.clamp(-OBS_CLIP, OBS_CLIP)
    with torch.no_grad():
        ref = actor(x).numpy()
    got = sess.run(["action"], {"obs": x.numpy()})[0]
    err = float(np.abs(got - ref).max())
    assert err < 1e-5, f"onnxruntime differs from torch by {err}"
    return err


# ---------------------------------------------------------------- golden observations
def _random_obstacles(rng):
    c = rng.uniform(-1.3, 1.3, (N_OBSTACLES, 2))
    r = rng.uniform(0.08, 0.15, (N_OBSTACLES, 1))
    return np.concatenate([c, r], 1)


def _random_eta(rng):
    if rng.random() < 0.25:
        return np.array(ETA_DEFAULT, dtype=np.float64)
    return np.array([rng.uniform(*ETA_RANGES[f]) for f in ETA_FIELDS])


def golden_cases(n_cases=96, seed=2024):
    rng = np.random.default_rng(seed)
    cases = []
    kinds = ["random", "close", "far", "failed", "flight", "close_failed"]
    for c in range(n_cases):
        kind = kinds[c % len(kinds)]
        obst = _random_obstacles(rng)
        goals = rng.uniform(-1.3, 1.3, (N_AGENTS, 2))
        vel = rng.uniform(-0.4, 0.4, (N_AGENTS, 2))
        if kind in ("random", "failed"):
            pos = rng.uniform(-1.5, 1.5, (N_AGENTS, 2))
        elif kind in ("close", "close_failed"):
            centre = rng.uniform(-1.0, 1.0, 2)
            pos = centre + rng.normal(0.0, 0.07, (N_AGENTS, 2))
            # closing velocities toward the cluster centre
            vel = (centre - pos) * rng.uniform(0.5, 3.0) + rng.normal(0, 0.05, (N_AGENTS, 2))
            # an obstacle right next to the cluster
            obst[0, :2] = centre + rng.normal(0, 0.15, 2)
        elif kind == "far":
            corners = np.array([[-1.4, -1.4], [1.4, 1.4], [-1.4, 1.4], [1.4, -1.4], [0.0, 0.0]])
            pos = corners[rng.permutation(N_AGENTS)] + rng.normal(0, 0.05, (N_AGENTS, 2))
            if rng.random() < 0.5:    # two of them close, the rest beyond r_sense
                pos[1] = pos[0] + rng.normal(0, 0.1, 2)
        else:  # flight: between a start and a goal
            starts = rng.uniform(-1.3, 1.3, (N_AGENTS, 2))
            s = rng.uniform(0, 1, (N_AGENTS, 1))
            pos = starts + s * (goals - starts)
            vel = (goals - starts)
            vel = vel / np.linalg.norm(vel, axis=1, keepdims=True) * rng.uniform(0, 0.4, (N_AGENTS, 1))
        if kind in ("failed", "close_failed") or rng.random() < 0.15:
            k = rng.integers(1, 3)
            vel[rng.choice(N_AGENTS, k, replace=False)] = 0.0
        cases.append((kind, pos, vel, goals, obst, _random_eta(rng)))
    # exact ties: agents 1 and 2 equidistant from agent 0; obstacles 3 and 5 equidistant (surface)
    pos = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.25], [0.0, -0.25]])
    vel = np.array([[0.1, 0.0], [-0.2, 0.0], [0.2, 0.0], [0.0, -0.1], [0.0, 0.0]])
    obst = _random_obstacles(rng) + [3.0, 3.0, 0.0]
    obst[3] = [0.75, 0.0, 0.125]
    obst[5] = [-0.75, 0.0, 0.125]
    obst[6] = [0.0, 0.6, 0.1]
    cases.append(("ties", pos, vel, rng.uniform(-1.3, 1.3, (N_AGENTS, 2)), obst,
                  np.array(ETA_DEFAULT)))
    cases.append(("ties", pos[[0, 2, 1, 4, 3]], vel, rng.uniform(-1.3, 1.3, (N_AGENTS, 2)),
                  obst[[0, 1, 2, 5, 4, 3, 6, 7]], np.array(ETA_DEFAULT)))
    return cases


def write_golden_obs(path, sess, mean, std, n_cases=96):
    out, n_cav, n_beyond, n_failed = [], 0, 0, 0
    for kind, pos, vel, goals, obst, eta in golden_cases(n_cases):
        obs = observations_np(pos, vel, goals, obst, eta)
        obs_n = normalise_np(obs, mean, std, OBS_CLIP)
        act = sess.run(["action"], {"obs": obs_n.astype(np.float32)})[0]
        n_cav += int(np.any(np.abs(obs[:, 42:44]) > 0))
        n_beyond += int(np.any(obs[:, 6 + 5 * (K_AGENTS - 1) + 4] == 0))
        n_failed += int(np.any(np.all(vel == 0, axis=1)))
        out.append({"kind": kind, "positions": pos.tolist(), "velocities": vel.tolist(),
                    "goals": goals.tolist(), "obstacles": obst.tolist(), "eta": list(map(float, eta)),
                    "obs": obs.tolist(), "obs_norm": obs_n.tolist(),
                    "action": act.astype(np.float64).tolist()})
    assert n_cav >= 8 and n_beyond >= 8 and n_failed >= 8, (n_cav, n_beyond, n_failed)
    doc = {"format": "laei-golden-obs/1",
           "note": "obs from training/obs_ref.py in float64; obs_norm = clip((obs-mean)/std, "
                   "-obs_clip, obs_clip) in float64; action = onnxruntime(policy.onnx, "
                   "float32(obs_norm)). goals[i] is agent i's assigned goal; obstacles rows are "
                   "(x, y, radius).",
           "counts": {"cases": len(out), "with_cav": n_cav, "with_agent_beyond_r_sense": n_beyond,
                      "with_failed_agent": n_failed},
           "cases": out}
    with open(path, "w") as f:
        json.dump(doc, f)
    return doc["counts"]


# ---------------------------------------------------------------- golden dynamics
def write_golden_dynamics(path, steps=100, seed=7):
    torch.set_num_threads(1)
    env = make_env(1, seed=seed, fixed_eta=True)
    sc = env.scenario
    env.reset()
    rng = np.random.default_rng(seed)
    pos = np.array([[0.0, 0.0], [0.09, 0.02], [-0.04, 0.095], [0.32, 0.0], [-0.6, 0.5]])
    vel = np.array([[0.2, 0.05], [-0.25, 0.0], [0.05, -0.2], [0.3, 0.0], [0.0, -0.1]])
    obst = np.array([[0.46, 0.0, 0.1], [-0.6, 0.7, 0.15], [0.0, -0.35, 0.12], [0.6, 0.6, 0.08],
                     [-0.45, -0.45, 0.1], [0.9, -0.5, 0.13], [-1.0, 0.0, 0.09],
                     [0.2, 0.95, 0.11]])
    sc.set_state(pos, vel, np.zeros((N_AGENTS, 2)), obst, np.array(ETA_DEFAULT))
    p0 = sc.positions()[0].double().numpy()
    v0 = sc.velocities()[0].double().numpy()
    actions = rng.uniform(-1.0, 1.0, (steps, N_AGENTS, 2)).astype(np.float32)
    states, contact_steps = [], 0
    for t in range(steps):
        env.step([torch.from_numpy(actions[t, i:i + 1]) for i in range(N_AGENTS)])
        p = sc.positions()[0].double().numpy()
        v = sc.velocities()[0].double().numpy()
        states.append({"positions": p.tolist(), "velocities": v.tolist()})
        dd = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(N_AGENTS) * 9
        do = np.linalg.norm(p[:, None] - obst[None, :, :2], axis=-1) - obst[None, :, 2]
        contact_steps += int((dd < 2 * PHYSICS["agent_radius"]).any()
                             or (do < PHYSICS["agent_radius"]).any())
    assert contact_steps >= 1
    doc = {"format": "laei-golden-dynamics/1", "dtype": "float32",
           "note": "VMAS 1.5.2 itself (float32 state; values are the exact float32 numbers). "
                   "actions are the forces given to env.step (clamped to [-1, 1] by VMAS, "
                   "times u_multiplier); states[t] is the state after step t.",
           "physics": PHYSICS, "contact_steps": contact_steps,
           "initial": {"positions": p0.tolist(), "velocities": v0.tolist(),
                       "obstacles": sc.obstacles()[0].double().numpy().tolist()},
           "actions": actions.astype(np.float64).tolist(), "states": states}
    with open(path, "w") as f:
        json.dump(doc, f)
    return contact_steps


# ---------------------------------------------------------------- curve, metadata
def write_curve(out_dir, curve, name):
    with open(os.path.join(out_dir, "reward_curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps", "mean_episode_reward", "success_rate"])
        for row in curve:
            w.writerow([row[0], row[1], f"{row[2]:.6f}", f"{row[3]:.6f}"])
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    if curve:
        x = [r[1] / 1e6 for r in curve]
        ax[0].plot(x, [r[2] for r in curve])
        ax[1].plot(x, [r[3] for r in curve])
    ax[0].set(xlabel="env steps (millions)", ylabel="mean episode reward (per agent)",
              title=f"{name}: reward")
    ax[1].set(xlabel="env steps (millions)", ylabel="agents on goal at episode end",
              title=f"{name}: success", ylim=(0, 1))
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "reward_curve.png"), dpi=110)
    plt.close(fig)


def git_revision():
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
    except Exception:
        return None


def metadata(ckpt, mean, std, evals):
    return {
        "format": "laei-policy/1",
        "name": ckpt["name"],
        "obs_dim": OBS_DIM,
        "act_dim": ACT_DIM,
        "input_name": "obs",
        "output_name": "action",
        "layout": [{"name": n, "offset": o, "len": l} for n, o, l in LAYOUT],
        "n_agents": N_AGENTS,
        "n_obstacles": N_OBSTACLES,
        "k_agents": K_AGENTS,
        "k_obstacles": K_OBSTACLES,
        "r_sense": R_SENSE,
        "cav_epsilon": CAV_EPS,
        "obs_mean": [float(x) for x in mean],
        "obs_std": [float(x) for x in std],
        "obs_clip": OBS_CLIP,
        "action_clip": 1.0,
        "physics": dict(PHYSICS),
        "episode_steps": EPISODE_STEPS,
        "goal_radius": GOAL_RADIUS,
        "arena": [-ARENA, -ARENA, ARENA, ARENA],
        "eta_fields": ETA_FIELDS,
        "eta_ranges": ETA_RANGES,
        "eta_default": ETA_DEFAULT,
        "eta_sampled_per_episode": not ckpt["mode"]["fixed_eta"],
        "reward": dict(ckpt.get("reward", REWARD), terms={
            "D": "previous distance - current distance to the assigned goal",
            "G": "goal_bonus once per assignment on arrival (dist < goal_radius) "
                 "+ hold_bonus every step with dist < goal_radius",
            "C": "-(number of agents and obstacles in contact: centre distance < sum of radii)",
            "S": "-(alpha_avoid * sum of shortfalls max(0, alpha_safe - d)/alpha_safe over the "
                 "other agents (centre-to-centre d) and obstacles (centre-to-surface d)) "
                 "- max(0, |v| - (1 + v_tol)*v_max)/v_max "
                 "- (outside arena ? 1 + distance outside : 0)",
            "T": "-1 every step with dist >= goal_radius (weight c_t)",
            **({"V": "-(c_sep * sum of shortfalls max(0, alpha_safe + sep_margin - d)/alpha_safe "
                     "+ c_viol * number with d < alpha_safe), over the other agents (centre-to-"
                     "centre d) and obstacles (centre-to-surface d); 0 with dist < goal_radius "
                     "(weight 1)"} if "c_sep" in ckpt.get("reward", {}) else {})}),
        "training": {
            "command": ckpt["command"],
            "seed": ckpt["seed"],
            "git_revision": git_revision(),
            "steps": ckpt["env_steps"],
            "iterations": ckpt["iterations"],
            "wall_seconds": round(ckpt["wall_seconds"], 1),
            "final_reward": ckpt["final_reward"],
            "success_rate": ckpt["success_rate"],
            "mode": ckpt["mode"],
            "recipe": ckpt.get("recipe", "v1"),
            "scenario": ckpt.get("scenario", {}),
            "algorithm": "MAPPO: shared actor 50-128-128-2 tanh, state-independent log-std; "
                         "centralised critic on all 5 normalised observations + alive mask",
            "hyperparameters": ckpt["args"],
            "eval_fixed_eta_default": evals,
        },
    }


def export_all(ckpt_path, out_dir=None, eval_episodes=200):
    torch.set_num_threads(1)
    ckpt = torch.load(ckpt_path, weights_only=False)
    out_dir = out_dir or os.path.join(ROOT, "models", ckpt["name"])
    os.makedirs(out_dir, exist_ok=True)
    actor = Actor()
    actor.load_state_dict(ckpt["actor"])
    actor.eval()
    mean = ckpt["obs_mean"].double().numpy()
    std = ckpt["obs_std"].double().numpy()
    onnx_path = os.path.join(out_dir, "policy.onnx")
    export_onnx(actor, onnx_path)
    sess = ort_session(onnx_path)
    err = verify_onnx(actor, sess)
    print(f"[export] {onnx_path}: {os.path.getsize(onnx_path)} bytes, onnxruntime vs torch "
          f"max |diff| = {err:.2e}", flush=True)
    from evaluate import evaluate
    evals = {"mixed": evaluate(actor, ckpt["obs_mean"], ckpt["obs_std"], eval_episodes, 12345, 0.5),
             "edge": evaluate(actor, ckpt["obs_mean"], ckpt["obs_std"], eval_episodes, 12346, 1.0)}
    print("[export] eval (fixed default eta): " + json.dumps(evals), flush=True)
    counts = write_golden_obs(os.path.join(out_dir, "golden_obs.json"), sess, mean, std)
    contacts = write_golden_dynamics(os.path.join(out_dir, "golden_dynamics.json"))
    write_curve(out_dir, ckpt["curve"], ckpt["name"])
    with open(os.path.join(out_dir, "metadata.json"), "w") as f:
        json.dump(metadata(ckpt, mean, std, evals), f, indent=1)
    print(f"[export] wrote {out_dir}: golden_obs {counts}, golden_dynamics contact steps "
          f"{contacts}", flush=True)
    return evals


if __name__ == "__main__":
    export_all(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)

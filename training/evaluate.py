"""Evaluate a checkpoint on the fixed-eta default scenario (eta = defaults, no reassignment, no
failures), deterministic policy (the actor's mean, clipped to [-1, 1]).

    training/.venv/bin/python training/evaluate.py training/checkpoints/laei.pt [--episodes 200]
    training/.venv/bin/python training/evaluate.py models/laei     # an exported model dir:
                                     # policy.onnx through onnxruntime, obs_mean/std from metadata

The same --seed gives the same episodes for every model. mean_episode_reward is measured with
the original reward (REWARD), whatever reward the model was trained with.
"""
import argparse
import json
import os
import sys

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from laei_scenario import EPISODE_STEPS, GOAL_RADIUS, N_AGENTS, PHYSICS, make_env  # noqa: E402
from mappo import Actor, RunningNorm  # noqa: E402


def load_actor(ckpt):
    actor = Actor()
    actor.load_state_dict(ckpt["actor"])
    actor.eval()
    return actor, ckpt["obs_mean"], ckpt["obs_std"]


@torch.no_grad()
def evaluate(actor, mean, std, episodes=200, seed=12345, edge_frac=0.5):
    torch.set_num_threads(1)
    env = make_env(episodes, seed=seed, fixed_eta=True, edge_frac=edge_frac)
    sc = env.scenario
    env.reset()
    r = PHYSICS["agent_radius"]
    prev_contact = None
    onsets = torch.zeros(episodes)
    contact_steps = torch.zeros(episodes)
    all_on_step = torch.full((episodes,), -1, dtype=torch.long)
    ep_ret = torch.zeros(episodes, N_AGENTS)
    for t in range(EPISODE_STEPS):
        obs = RunningNorm.apply(sc.all_obs(), mean, std)
        act = actor(obs).clamp(-1, 1)
        env.step([act[:, i] for i in range(N_AGENTS)])
        ep_ret += sc.rew
        pos = sc.positions()
        obst = sc.obstacles()
        dd = torch.linalg.vector_norm(pos.unsqueeze(1) - pos.unsqueeze(2), dim=-1)
        iu = torch.triu_indices(N_AGENTS, N_AGENTS, 1)
        aa = dd[:, iu[0], iu[1]] < 2 * r                                 # [E, 10]
        do = torch.linalg.vector_norm(pos.unsqueeze(2) - obst[:, None, :, :2], dim=-1)
        ao = (do < obst[:, None, :, 2] + r).flatten(1)                   # [E, 40]
        contact = torch.cat([aa, ao], 1)
        if prev_contact is None:
            prev_contact = torch.zeros_like(contact)
        onsets += (contact & ~prev_contact).float().sum(1)
        contact_steps += contact.any(1).float()
        prev_contact = contact
        dist = torch.linalg.vector_norm(sc.goals() - pos, dim=-1)
        all_on = (dist < GOAL_RADIUS).all(1)
        all_on_step = torch.where((all_on_step < 0) & all_on, torch.full_like(all_on_step, t + 1),
                                  all_on_step)
    dist = torch.linalg.vector_norm(sc.goals() - sc.positions(), dim=-1)
    on_end = (dist < GOAL_RADIUS).float()
    done = all_on_step > 0
    speed = torch.linalg.vector_norm(sc.velocities(), dim=-1)
    return {
        "episodes": episodes,
        "edge_frac": edge_frac,
        "on_goal_at_end": on_end.mean().item(),
        "episodes_all_on_goal_at_end": on_end.all(1).float().mean().item(),
        "collisions_per_episode": onsets.mean().item(),
        "episodes_with_collision": (onsets > 0).float().mean().item(),
        "contact_steps_per_episode": contact_steps.mean().item(),
        "episodes_all_on_goal_ever": done.float().mean().item(),
        "mean_steps_until_all_on_goal": (all_on_step[done].float().mean().item()
                                         if done.any() else None),
        # every episode, one that never had all agents on goal counted as EPISODE_STEPS (the way
        # `laei eval` counts an incomplete run as --max-steps)
        "mean_steps_all_on_goal_or_limit": torch.where(done, all_on_step,
                                                       torch.full_like(all_on_step, EPISODE_STEPS)
                                                       ).float().mean().item(),
        "mean_final_dist": dist.mean().item(),
        "mean_final_speed": speed.mean().item(),
        "mean_episode_reward": ep_ret.mean().item(),
    }


class OnnxActor:
    """policy.onnx of an exported model dir, callable like Actor (deterministic mean)."""

    def __init__(self, model_dir):
        import onnxruntime as ort
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        self.sess = ort.InferenceSession(os.path.join(model_dir, "policy.onnx"), so,
                                         providers=["CPUExecutionProvider"])

    def __call__(self, x):
        flat = x.reshape(-1, x.shape[-1]).numpy().astype("float32")
        out = self.sess.run(["action"], {"obs": flat})[0]
        return torch.from_numpy(out).reshape(*x.shape[:-1], out.shape[-1])


def load_model_dir(model_dir):
    with open(os.path.join(model_dir, "metadata.json")) as f:
        meta = json.load(f)
    mean = torch.tensor(meta["obs_mean"], dtype=torch.float64)
    std = torch.tensor(meta["obs_std"], dtype=torch.float64)
    return OnnxActor(model_dir), mean, std


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint", help="a .pt checkpoint or an exported model dir")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=12345)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if os.path.isdir(args.checkpoint):
        actor, mean, std = load_model_dir(args.checkpoint)
    else:
        ckpt = torch.load(args.checkpoint, weights_only=False)
        actor, mean, std = load_actor(ckpt)
    res = {"mixed": evaluate(actor, mean, std, args.episodes, args.seed, 0.5),
           "edge": evaluate(actor, mean, std, args.episodes, args.seed + 1, 1.0)}
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()

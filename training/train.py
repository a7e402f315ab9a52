"""Compact MAPPO on the VMAS `laei_nav` scenario; writes training/checkpoints/<name>.pt and then
models/<name>/ through export.py.

    training/train.sh laei --seed 0      # LAEI: eta per episode, reassignment, failures
    training/train.sh ppo  --seed 0      # baseline: fixed default eta, no reassignment/failures
"""
import argparse
import json
import os
import random
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from laei_scenario import (EPISODE_STEPS, N_AGENTS, REWARD, REWARD_V2, REWARD_V3,  # noqa: E402
                           make_env)
from mappo import Actor, Critic, RunningNorm  # noqa: E402

MODES = {
    "laei": dict(fixed_eta=False, reassign=True, failures=True),
    "ppo": dict(fixed_eta=True, reassign=False, failures=False),
}
# Scenario options and reward by recipe (README "Recipe v2"). v1 is what models/laei and
# models/ppo were trained with (their recorded commands reproduce them); v2 changes the LAEI
# model's reward and sampling only.
RECIPES = {
    "v1": {"laei": dict(reward=REWARD), "ppo": dict(reward=REWARD)},
    "v2": {"laei": dict(reward=REWARD_V2, p_default_eta=0.25, p_parked=0.25, edge_frac=0.65),
           "ppo": dict(reward=REWARD)},
    # v3 (README "Recipe v3"): v2 + separation kept by the policy (alpha_safe + the filter's
    # margin, REWARD_V3) + a failed agent in an obstacle gap on another's line (drawn in 45 %
    # of the episodes, ~29 % fit: place_gap), c_t = 0.03
    "v3": {"laei": dict(reward=REWARD_V3, p_default_eta=0.25, p_parked=0.25, edge_frac=0.65,
                        p_gap=0.45),
           "ppo": dict(reward=REWARD)},
}


def parse(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("name", choices=sorted(MODES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recipe", choices=sorted(RECIPES), default="v1",
                    help="reward and scenario sampling (README: v1 = the shipped models, "
                         "v2 = time penalty, speed dead zone, default-eta/parked/edge episodes, "
                         "v3 = v2 + separation from alpha_safe + margin, failed-UAV gaps)")
    ap.add_argument("--minutes", type=float, default=28.0, help="wall-time budget of training")
    ap.add_argument("--num-envs", type=int, default=512)
    ap.add_argument("--horizon", type=int, default=100, help="steps per rollout (divides 200)")
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--minibatches", type=int, default=32)
    ap.add_argument("--lr", type=float, default=7e-4)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--lam", type=float, default=0.95)
    ap.add_argument("--clip", type=float, default=0.2)
    ap.add_argument("--ent", type=float, default=0.0)
    ap.add_argument("--out", default=None, help="model dir (default <repo>/models/<name>)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-export", action="store_true")
    ap.add_argument("--init", default=None,
                    help="warm start: actor, critic and observation statistics from this "
                         "checkpoint (fresh optimiser; lr schedule over --minutes as usual)")
    ap.add_argument("--ckpt", default=None,
                    help="checkpoint path (default training/checkpoints/<name>.pt)")
    return ap.parse_args(argv)


def seed_all(seed):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = parse(argv)
    torch.set_num_threads(args.threads)
    seed_all(args.seed)
    root = os.path.dirname(HERE)
    out = args.out or os.path.join(root, "models", args.name)
    ckpt_dir = os.path.join(HERE, "checkpoints")
    os.makedirs(ckpt_dir, exist_ok=True)
    command = "training/train.sh " + " ".join(argv)

    B, T = args.num_envs, args.horizon
    assert EPISODE_STEPS % T == 0
    scenario = RECIPES[args.recipe][args.name]
    env = make_env(B, seed=args.seed, **MODES[args.name], **scenario)
    sc = env.scenario
    actor, critic = Actor(), Critic()
    opt_a = torch.optim.Adam(actor.parameters(), lr=args.lr, eps=1e-5)
    opt_c = torch.optim.Adam(critic.parameters(), lr=args.lr, eps=1e-5)
    norm = RunningNorm()
    if args.init:
        init = torch.load(args.init, weights_only=False)
        actor.load_state_dict(init["actor"])
        critic.load_state_dict(init["critic"])
        norm.load_state_dict(init["norm"])
        print(f"[train] warm start from {args.init} ({init.get('recipe')}, "
              f"{init.get('env_steps')} env steps)", flush=True)

    env.reset()
    obs = sc.all_obs().clone()                      # [B, 5, 50]
    alive = sc.alive.clone()
    ep_ret = torch.zeros(B, N_AGENTS)
    curve, last_rew, last_succ = [], float("nan"), float("nan")
    t_start = time.time()
    budget = args.minutes * 60.0
    env_steps, it = 0, 0
    print(f"[train] {args.name} recipe={args.recipe} seed={args.seed} envs={B} horizon={T} "
          f"budget={args.minutes} min", flush=True)
    while True:
        elapsed = time.time() - t_start
        if elapsed > budget:
            break
        frac = min(1.0, elapsed / budget)
        for opt in (opt_a, opt_c):
            for g in opt.param_groups:
                g["lr"] = args.lr * max(0.05, 1.0 - frac)
        mean, std = norm.frozen()
        t_roll = time.time()
        # ---------------- rollout ----------------
        buf_obs = torch.zeros(T, B, N_AGENTS, 50)
        buf_act = torch.zeros(T, B, N_AGENTS, 2)
        buf_logp = torch.zeros(T, B, N_AGENTS)
        buf_rew = torch.zeros(T, B, N_AGENTS)
        buf_val = torch.zeros(T, B, N_AGENTS)
        buf_next_val = torch.zeros(T, B, N_AGENTS)
        buf_alive = torch.zeros(T, B, N_AGENTS, dtype=torch.bool)
        buf_cont = torch.zeros(T, B, N_AGENTS)     # 1 if the agent's episode continues after t
        raw = []
        ep_rewards, ep_success = [], []
        with torch.no_grad():
            on = RunningNorm.apply(obs, mean, std)
            val = critic(on, alive)
            for t in range(T):
                d = actor.dist(on)
                a = d.sample()
                buf_obs[t], buf_act[t], buf_logp[t] = on, a, d.log_prob(a).sum(-1)
                buf_val[t], buf_alive[t] = val, alive
                raw.append(obs[alive])
                act = a.clamp(-1.0, 1.0)
                env.step([act[:, i] for i in range(N_AGENTS)])
                rew = sc.rew.clone()
                buf_rew[t] = rew
                ep_ret += rew
                obs2, alive2 = sc.all_obs().clone(), sc.alive.clone()
                on2 = RunningNorm.apply(obs2, mean, std)
                val2 = critic(on2, alive2)
                buf_next_val[t] = val2 * alive2        # a failed agent's value is 0 (terminal)
                buf_cont[t] = alive2.float()
                if int(sc.t[0]) >= EPISODE_STEPS:      # all envs end together (time limit)
                    buf_cont[t] = 0.0                  # stop the GAE trace, keep the bootstrap
                    ep_rewards.append(ep_ret.mean().item())
                    dist = torch.linalg.vector_norm(sc.goals() - sc.positions(), dim=-1)
                    ok = (dist < 0.05) & sc.alive
                    ep_success.append((ok.float().sum() / sc.alive.float().sum()).item())
                    ep_ret.zero_()
                    env.reset()
                    obs2, alive2 = sc.all_obs().clone(), sc.alive.clone()
                    on2 = RunningNorm.apply(obs2, mean, std)
                    val2 = critic(on2, alive2)
                obs, alive, on, val = obs2, alive2, on2, val2
            # ---------------- GAE ----------------
            adv = torch.zeros(T, B, N_AGENTS)
            gae = torch.zeros(B, N_AGENTS)
            for t in reversed(range(T)):
                delta = buf_rew[t] + args.gamma * buf_next_val[t] - buf_val[t]
                gae = delta + args.gamma * args.lam * buf_cont[t] * gae
                adv[t] = gae
            ret = adv + buf_val
        env_steps += T * B
        norm.update(torch.cat(raw, 0))
        t_upd = time.time()
        t_roll = t_upd - t_roll
        # ---------------- PPO update ----------------
        flat = lambda x: x.reshape(T * B, *x.shape[2:])
        f_obs, f_act, f_logp = flat(buf_obs), flat(buf_act), flat(buf_logp)
        f_adv, f_ret, f_alive = flat(adv), flat(ret), flat(buf_alive)
        m = f_alive.float()
        a_mean = (f_adv * m).sum() / m.sum()
        a_std = (((f_adv - a_mean) ** 2 * m).sum() / m.sum()).sqrt()
        f_adv = (f_adv - a_mean) / (a_std + 1e-8)
        n = T * B
        mb = n // args.minibatches
        stats = []
        for _ in range(args.epochs):
            perm = torch.randperm(n)
            for k in range(args.minibatches):
                idx = perm[k * mb:(k + 1) * mb]
                o, al = f_obs[idx], f_alive[idx]
                w = al.float()
                d = actor.dist(o)
                logp = d.log_prob(f_act[idx]).sum(-1)
                ratio = (logp - f_logp[idx]).exp()
                A = f_adv[idx]
                pg = -torch.min(ratio * A, ratio.clamp(1 - args.clip, 1 + args.clip) * A)
                ent = d.entropy().sum(-1)
                loss_a = ((pg - args.ent * ent) * w).sum() / w.sum()
                opt_a.zero_grad()
                loss_a.backward()
                torch.nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
                opt_a.step()
                v = critic(o, al)
                loss_c = (((v - f_ret[idx]) ** 2) * w).sum() / w.sum()
                opt_c.zero_grad()
                loss_c.backward()
                torch.nn.utils.clip_grad_norm_(critic.parameters(), 1.0)
                opt_c.step()
                with torch.no_grad():
                    kl = (((ratio - 1) - (logp - f_logp[idx])) * w).sum() / w.sum()
                stats.append((loss_a.item(), loss_c.item(), kl.item()))
        it += 1
        t_upd = time.time() - t_upd
        if ep_rewards:
            last_rew, last_succ = float(np.mean(ep_rewards)), float(np.mean(ep_success))
            curve.append((it, env_steps, last_rew, last_succ))
        s = np.mean(stats, 0)
        print(f"[train] it {it:4d} steps {env_steps:9d} t {time.time() - t_start:6.0f}s "
              f"ep_rew {last_rew:7.2f} success {last_succ:5.3f} "
              f"loss_a {s[0]:+.4f} loss_c {s[1]:.4f} kl {s[2]:.4f} "
              f"std {actor.log_std.exp().mean().item():.3f} roll {t_roll:.1f}s upd {t_upd:.1f}s",
              flush=True)
        # the policy was trained on inputs normalised with (mean, std): that is what we export
        ckpt = {
            "name": args.name, "seed": args.seed, "command": command, "mode": MODES[args.name],
            "recipe": args.recipe,
            "scenario": {k: v for k, v in scenario.items() if k != "reward"},
            "reward": dict(scenario["reward"]),
            "actor": actor.state_dict(), "critic": critic.state_dict(),
            "obs_mean": mean, "obs_std": std, "norm": norm.state_dict(),
            "curve": curve, "env_steps": env_steps, "iterations": it,
            "wall_seconds": time.time() - t_start,
            "final_reward": float(np.mean([c[2] for c in curve[-5:]])) if curve else None,
            "success_rate": float(np.mean([c[3] for c in curve[-5:]])) if curve else None,
            "args": vars(args),
        }
    ckpt_path = args.ckpt or os.path.join(ckpt_dir, f"{args.name}.pt")
    os.makedirs(os.path.dirname(os.path.abspath(ckpt_path)), exist_ok=True)
    torch.save(ckpt, ckpt_path)
    print(f"[train] done: {it} iterations, {env_steps} env steps, "
          f"{ckpt['wall_seconds']:.0f} s, final reward {ckpt['final_reward']}, "
          f"success {ckpt['success_rate']}; checkpoint {ckpt_path}", flush=True)
    if not args.no_export:
        import export
        export.export_all(ckpt_path, out)


if __name__ == "__main__":
    main()

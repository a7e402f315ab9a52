"""The VMAS scenario's torch observation equals the numpy float64 reference (obs_ref.py), and the
scenario's physics is VMAS's as documented in README.md.

Run: training/.venv/bin/python training/test_scenario.py   (or pytest training/test_scenario.py)
"""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from laei_scenario import N_AGENTS, PHYSICS, LaeiNavScenario, compute_obs, make_env  # noqa: E402
from obs_ref import observation_np, observations_np  # noqa: E402

torch.set_num_threads(1)
TOL = 2e-5   # float32 scenario vs float64 reference on the same (float32) state


def _compare(sc, nb):
    pos = sc.positions().double().numpy()
    vel = sc.velocities().double().numpy()
    goals = sc.goals().double().numpy()
    obst = sc.obstacles().double().numpy()
    eta = sc.eta.double().numpy()
    got = sc.all_obs().double().numpy()
    worst = 0.0
    for b in range(nb):
        ref = observations_np(pos[b], vel[b], goals[b], obst[b], eta[b])
        scale = np.maximum(1.0, np.abs(ref))
        err = np.abs(got[b] - ref) / scale
        worst = max(worst, float(err.max()))
        assert err.max() < TOL, (b, np.argwhere(err >= TOL), got[b][err >= TOL], ref[err >= TOL])
    return worst


def test_obs_matches_reference_along_rollouts():
    nb = 64
    env = make_env(nb, seed=3, reassign=True, failures=True, p_failure=1.0, fail_window=(2, 20))
    sc = env.scenario
    env.reset()
    _compare(sc, nb)
    g = torch.Generator().manual_seed(0)
    for step in range(40):
        acts = [torch.rand(nb, 2, generator=g) * 2 - 1 for _ in range(5)]
        env.step(acts)
        _compare(sc, nb)
    # failures happened: failed agents have zero velocity and still occupy neighbour slots
    assert (~sc.alive).any()
    dead = ~sc.alive
    assert torch.all(sc.velocities()[dead] == 0)


def test_obs_special_cases():
    rng = np.random.default_rng(1)
    env = make_env(1, seed=0)
    sc = env.scenario
    env.reset()
    for case in range(200):
        pos = rng.uniform(-1.5, 1.5, (5, 2))
        if case % 3 == 0:   # close encounter: agents 0..2 within a few radii, closing in
            pos[1] = pos[0] + rng.normal(0, 0.08, 2)
            pos[2] = pos[0] + rng.normal(0, 0.08, 2)
        if case % 5 == 0:   # far apart, beyond r_sense
            pos = np.array([[-1.4, -1.4], [1.4, 1.4], [-1.4, 1.4], [1.4, -1.4], [0, 0]]) \
                + rng.normal(0, 0.05, (5, 2))
        vel = rng.uniform(-0.4, 0.4, (5, 2))
        if case % 4 == 0:
            vel[rng.integers(5)] = 0.0
        goals = rng.uniform(-1.3, 1.3, (5, 2))
        obst = np.concatenate([rng.uniform(-1.3, 1.3, (8, 2)), rng.uniform(0.08, 0.15, (8, 1))], 1)
        eta = rng.uniform(0, 1, 6)
        sc.set_state(pos, vel, goals, obst, eta)
        _compare(sc, 1)
    # exact zero distance contributes nothing, and masks/zero padding
    p = np.zeros((5, 2)); p[1] = [3.0, 0.0]; p[3] = [0.0, 2.0]; p[4] = [-2.0, 0.0]
    o = observation_np(p, np.ones((5, 2)), np.zeros((5, 2)), np.zeros((8, 3)) + [5, 5, 0.1],
                       np.zeros(6), 0)
    assert o[42] == 0 and o[43] == 0
    assert o[10] == 1.0 and np.all(o[11:26] == 0)          # one neighbour (agent 2) in range
    assert np.all(o[26:42] == 0)                           # obstacles out of range


def test_physics_is_vmas():
    """One VMAS step equals the documented formula (README 'Dynamics as VMAS 1.5.2 implements
    them'), including contact forces."""
    env = make_env(1, seed=0)
    sc = env.scenario
    env.reset()
    pos = np.array([[0.0, 0.0], [0.095, 0.01], [1.0, 1.0], [-1.0, 1.0], [0.5, -1.0]])
    vel = np.array([[0.2, 0.0], [-0.2, 0.0], [0.0, 0.0], [0.1, 0.1], [0.0, 0.0]])
    obst = np.array([[1.0, 1.14, 0.1]] + [[10.0 + 3 * k, 10.0, 0.1] for k in range(7)])
    sc.set_state(pos, vel, np.zeros((5, 2)), obst, np.zeros(6))
    u = np.array([[1.0, 0.5], [-0.3, 2.0], [0.0, 1.0], [0.0, 0.0], [-1.0, -1.0]])
    env.step([torch.tensor(u[i:i + 1], dtype=torch.float32) for i in range(5)])
    got_p = sc.positions()[0].double().numpy()
    got_v = sc.velocities()[0].double().numpy()
    p, v = reference_step(pos, vel, u, obst)
    assert np.abs(got_p - p).max() < 1e-5 and np.abs(got_v - v).max() < 1e-5, (got_p - p, got_v - v)


def reference_step(pos, vel, u, obst):
    """The documented dynamics in float64 (what sim/ ports)."""
    dt, sub = PHYSICS["dt"], PHYSICS["substeps"]
    h = dt / sub
    k, F, r = PHYSICS["contact_margin"], PHYSICS["collision_force"], PHYSICS["agent_radius"]
    u = np.clip(u, -1, 1) * PHYSICS["u_range"] * PHYSICS["u_multiplier"]
    pos, vel = pos.copy(), vel.copy()
    n = pos.shape[0]
    for s in range(sub):
        if s == 0:
            vel = vel * (1 - PHYSICS["drag"])
        f = u.copy()
        def contact(pa, pb, dmin):
            d = np.linalg.norm(pa - pb)
            if d > dmin or d < 1e-6:
                return np.zeros(2)
            pen = k * np.logaddexp(0.0, (dmin - d) / k)
            return F * (pa - pb) / d * pen
        for i in range(n):
            for j in range(i + 1, n):
                fa = contact(pos[i], pos[j], 2 * r)
                f[i] += fa
                f[j] -= fa
            for o in obst:
                f[i] += contact(pos[i], o[:2], r + o[2])
        vel = vel + f / PHYSICS["mass"] * h
        pos = pos + vel * h
    return pos, vel


def test_recipe_v2_sampling_and_reward():
    """Recipe v2: parked agents start on their goals (spaced from every other start, no arrival
    bonus), a share of the episodes flies eta_default, the time penalty and the speed dead zone."""
    from laei_scenario import REWARD_V2, SPACING
    torch.manual_seed(0)
    env = make_env(256, seed=3, fixed_eta=False, reward=REWARD_V2, p_default_eta=0.25,
                   p_parked=0.25, edge_frac=0.65)
    sc = env.scenario
    env.reset()
    pos, goals = sc.positions(), sc.goals()
    parked = torch.linalg.vector_norm(goals - pos, dim=-1) < 1e-6
    assert 0 < parked.any(1).float().mean() < 0.5 and parked.sum(1).max() <= 2
    assert torch.equal(sc.arrived, parked)
    d = torch.cdist(pos, pos) + torch.eye(N_AGENTS) * 9
    assert d.min() > SPACING - 1e-5
    dflt = (sc.eta == sc.eta_default).all(1).float().mean()
    assert 0.1 < dflt < 0.4
    # one step with zero action: parked agents get only the hold bonus, the others pay c_t
    env.step([torch.zeros(256, 2) for _ in range(N_AGENTS)])
    T = sc.terms["T"]
    away = torch.linalg.vector_norm(sc.goals() - sc.positions(), dim=-1) >= 0.05
    assert torch.all(T[parked] == 0) and torch.all(T[away] == -1) and torch.all(T[~away] == 0)
    assert torch.all(sc.terms["G"][parked] == REWARD_V2["hold_bonus"])
    # the speed excess counts only above (1 + v_tol) * v_max
    vel = torch.zeros(256, N_AGENTS, 2)
    vmax = sc.eta[:, 2:3]
    vel[..., 0] = 1.05 * vmax
    sc._compute_reward(sc.positions(), vel)
    S_in = sc.terms["S"].clone()
    vel[..., 0] = 1.3 * vmax
    sc._compute_reward(sc.positions(), vel)
    assert torch.allclose(S_in - sc.terms["S"], torch.full_like(S_in, 0.2), atol=1e-4)


def test_recipe_v3_gap_sampling_and_separation_reward():
    """Recipe v3: gap episodes put a failed, frozen agent f on another agent j's straight line
    with an obstacle surface 1.0-1.9 alpha_safe (or 2.4-3.2) beside it, and f stays there; the
    separation term V counts from alpha_safe + SEP_MARGIN, adds c_viol per neighbour or surface
    within alpha_safe, and is not paid on the goal."""
    from laei_scenario import KEEP, REWARD_V3, SEP_MARGIN, SPACING
    torch.manual_seed(0)
    nb = 256
    env = make_env(nb, seed=5, fixed_eta=False, reassign=True, failures=True, reward=REWARD_V3,
                   p_default_eta=0.25, p_parked=0.25, edge_frac=0.65, p_gap=0.5)
    sc = env.scenario
    env.reset()
    gap = sc.gap_failed >= 0
    assert 0.25 < gap.float().mean() <= 0.5, gap.float().mean()
    assert torch.all((~sc.alive).sum(1) == gap.long())
    b = torch.nonzero(gap).flatten()
    f, j = sc.gap_failed[b], sc.gap_victim[b]
    pos, goals, obst = sc.positions(), sc.goals(), sc.obstacles()
    F, s, g = pos[b, f], pos[b, j], goals[b, j]
    e = (g - s) / torch.linalg.vector_norm(g - s, dim=-1, keepdim=True)
    rel = F - s
    off = (rel[:, 0] * e[:, 1] - rel[:, 1] * e[:, 0]).abs()           # distance to j's line
    along = (rel * e).sum(-1) / torch.linalg.vector_norm(g - s, dim=-1)
    assert off.max() <= 0.03 + 1e-5 and along.min() > 0.3 and along.max() < 0.7
    surf = (torch.linalg.vector_norm(obst[b, :, :2] - F.unsqueeze(1), dim=-1)
            - obst[b, :, 2]).min(1).values / sc.eta[b, 0]
    assert surf.min() > 1.0 - 1e-4 and surf.max() < 3.2 + 1e-4
    assert ((surf < 1.9 + 1e-4).float().mean()) > 0.6                 # mostly impassable
    others = torch.ones(len(b), N_AGENTS, dtype=torch.bool)
    others[torch.arange(len(b)), f] = False
    dF = torch.linalg.vector_norm(pos[b] - F.unsqueeze(1), dim=-1)
    assert dF[others].min() > SPACING - 1e-5
    # f never moves, even when pushed
    for _ in range(20):
        env.step([torch.rand(nb, 2) * 2 - 1 for _ in range(N_AGENTS)])
    assert torch.equal(sc.positions()[b, f], F) and torch.all(sc.velocities()[b, f] == 0)
    assert torch.all(sc.gap_failed[~gap] == -1)
    # V: agent 0 beside agent 1 at alpha_safe + margin/2, then inside alpha_safe, then on goal
    env1 = make_env(1, seed=0, reward=REWARD_V3)
    sc1 = env1.scenario
    env1.reset()
    a = 0.15
    eta = np.array([a, 1.0, 0.3, 2.0, 0.05, 0.0])
    far = np.array([[-1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [0.0, 1.2]])
    obst1 = np.array([[5.0 + k, 5.0, 0.1] for k in range(8)])
    goals1 = far + 0.5
    for d, want in ((a + SEP_MARGIN / 2, -(SEP_MARGIN / 2) / a),
                    (a - 0.02, -(SEP_MARGIN + 0.02) / a - REWARD_V3["c_viol"])):
        p = far.copy()
        p[1] = p[0] + [d, 0.0]
        sc1.set_state(p, np.zeros((5, 2)), goals1, obst1, eta)
        sc1._compute_reward(sc1.positions(), sc1.velocities())
        V = sc1.terms["V"][0]
        assert abs(float(V[0]) - want) < 1e-4 and abs(float(V[1]) - want) < 1e-4, (d, V, want)
        assert torch.all(V[2:] == 0)
    g2 = goals1.copy()
    g2[0] = p[0]
    sc1.set_state(p, np.zeros((5, 2)), g2, obst1, eta)
    sc1._compute_reward(sc1.positions(), sc1.velocities())
    assert float(sc1.terms["V"][0, 0]) == 0 and float(sc1.terms["V"][0, 1]) < 0
    assert KEEP > 0


if __name__ == "__main__":
    test_recipe_v3_gap_sampling_and_separation_reward()
    test_recipe_v2_sampling_and_reward()
    test_obs_matches_reference_along_rollouts()
    test_obs_special_cases()
    test_physics_is_vmas()
    print("ok")

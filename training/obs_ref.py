"""Pure-numpy float64 reference of the `laei_nav` observation (docs/policy-interface.md).

This module is the definition the golden files are computed from; the VMAS scenario's torch
implementation (laei_scenario.py) is tested against it (test_scenario.py), and the Rust port is
tested against the goldens.
"""
import numpy as np

N_AGENTS = 5
N_OBSTACLES = 8
K_AGENTS = 4
K_OBSTACLES = 4
R_SENSE = 1.0
CAV_EPS = 1e-3
OBS_DIM = 50
ACT_DIM = 2

LAYOUT = [
    ("goal_rel", 0, 2),
    ("pos", 2, 2),
    ("vel", 4, 2),
    ("agents", 6, 20),
    ("obstacles", 26, 16),
    ("cav", 42, 2),
    ("eta", 44, 6),
]

ETA_FIELDS = ["alpha_safe", "alpha_avoid", "v_max", "tau_comm", "tau_reassign", "rho_recover"]
ETA_RANGES = {
    "alpha_safe": [0.08, 0.25],
    "alpha_avoid": [0.5, 2.0],
    "v_max": [0.15, 0.40],
    "tau_comm": [1.0, 5.0],
    "tau_reassign": [0.01, 0.2],
    "rho_recover": [0.0, 1.0],
}
ETA_DEFAULT = [0.15, 1.0, 0.3, 2.0, 0.05, 0.0]


def observation_np(positions, velocities, goals, obstacles, eta, i):
    """Observation of agent `i` (50 float64 values).

    positions, velocities: [n, 2]; goals: [n, 2] (goals[j] is the goal *assigned* to agent j);
    obstacles: [m, 3] rows (x, y, radius); eta: [6].
    """
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    obst = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    eta = np.asarray(eta, dtype=np.float64)
    n = p.shape[0]
    o = np.zeros(OBS_DIM, dtype=np.float64)
    pi, vi = p[i], v[i]
    o[0:2] = g[i] - pi
    o[2:4] = pi
    o[4:6] = vi

    # Neighbouring agents: within r_sense, nearest first, ties by index, first K_AGENTS.
    cand = []
    for j in range(n):
        if j == i:
            continue
        rel = p[j] - pi
        d = float(np.sqrt(rel[0] * rel[0] + rel[1] * rel[1]))
        if d <= R_SENSE:
            cand.append((d, j))
    cand.sort(key=lambda t: (t[0], t[1]))
    cav = np.zeros(2, dtype=np.float64)
    for slot, (d, j) in enumerate(cand[:K_AGENTS]):
        rel = p[j] - pi
        rv = v[j] - vi
        base = 6 + 5 * slot
        o[base:base + 2] = rel
        o[base + 2:base + 4] = rv
        o[base + 4] = 1.0
        if d > 0.0:
            closing = max(0.0, -(rv[0] * rel[0] + rv[1] * rel[1]))
            mag = closing / (d ** 3 + CAV_EPS)
            cav += mag * (-rel) / d
    # Obstacles: surface distance within r_sense, nearest surface first, ties by index.
    cand = []
    for k in range(obst.shape[0]):
        rel = obst[k, :2] - pi
        d = float(np.sqrt(rel[0] * rel[0] + rel[1] * rel[1])) - obst[k, 2]
        if d <= R_SENSE:
            cand.append((d, k))
    cand.sort(key=lambda t: (t[0], t[1]))
    for slot, (d, k) in enumerate(cand[:K_OBSTACLES]):
        base = 26 + 4 * slot
        o[base:base + 2] = obst[k, :2] - pi
        o[base + 2] = obst[k, 2]
        o[base + 3] = 1.0
    o[42:44] = cav
    o[44:50] = eta
    return o


def observations_np(positions, velocities, goals, obstacles, eta):
    """All agents' observations, [n, 50]. `eta` is [6] (shared) or [n, 6] (per agent)."""
    eta = np.asarray(eta, dtype=np.float64)
    n = np.asarray(positions).shape[0]
    etas = eta if eta.ndim == 2 else np.tile(eta, (n, 1))
    return np.stack([observation_np(positions, velocities, goals, obstacles, etas[i], i)
                     for i in range(n)])


def normalise_np(obs, mean, std, clip):
    return np.clip((np.asarray(obs, dtype=np.float64) - np.asarray(mean, dtype=np.float64))
                   / np.asarray(std, dtype=np.float64), -clip, clip)

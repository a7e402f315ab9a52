"""VMAS 1.5.2 scenario `laei_nav` (docs/policy-interface.md).

5 holonomic disc agents (r = 0.05) fly to assigned goals among 8 non-movable disc obstacles in an
unbounded VMAS world; the arena [-1.5, 1.5]^2 is enforced only by a reward penalty.

Besides what VMAS needs (make_world / reset_world_at / observation / reward / info / done), the
scenario keeps the supervisory state of each vectorised environment:

* `goal_all [B, 5, 2]` the five goal points, `assign [B, 5]` which goal each agent flies to;
* `eta [B, 6]` the guidance vector of the episode (sampled per episode unless `fixed_eta`);
* `alive [B, 5]`, the failure injected in ~30 % of the episodes when `failures=True`;
* the in-the-loop pairwise goal exchange when `reassign=True`.

All per-step bookkeeping (reward, failure, reassignment) happens in `post_step`, so that
`env.step` returns observations that already reflect the new assignment.
"""
import itertools
import math

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import Color

from obs_ref import (CAV_EPS, ETA_DEFAULT, ETA_FIELDS, ETA_RANGES, K_AGENTS, K_OBSTACLES,
                     N_AGENTS, N_OBSTACLES, OBS_DIM, R_SENSE)

# Physics (metadata `physics`).
PHYSICS = dict(dt=0.1, substeps=2, drag=0.25, mass=1.0, u_range=1.0, u_multiplier=1.0,
               agent_radius=0.05, collision_force=500.0, contact_margin=1e-3)
EPISODE_STEPS = 200
ARENA = 1.5
GOAL_RADIUS = 0.05
OBST_R_RANGE = (0.08, 0.15)
KEEP = PHYSICS["agent_radius"] + 0.15          # r_uav + alpha_safe(default)
SPACING = 1.5 * KEEP                            # starts (goals) pairwise
OBST_GAP = 2 * KEEP + 0.05                      # obstacle surfaces pairwise

# Reward (metadata `reward`); see README.md "Reward".
REWARD = dict(
    c_d=5.0,            # D_i: progress toward the assigned goal (prev dist - current dist)
    c_g=1.0,            # G_i: goal_bonus once on arrival + hold_bonus every step within goal_radius
    c_c=4.0,            # C_i: -1 per contact (agent or obstacle) per step
    c_s=0.5,            # S_i: -(separation shortfall, speed excess, out of arena)
    goal_bonus=5.0,
    hold_bonus=0.1,
    goal_radius=GOAL_RADIUS,
    arena=ARENA,
    c_t=0.0,            # T_i: -1 every step the agent is not within goal_radius (v2: 0.05)
    v_tol=0.0,          # speed excess counted above (1 + v_tol) * v_max (v2: 0.1)
)
# The LAEI model's reward in recipe v2 (README "Recipe v2"): a time penalty, so that a UAV
# stalled short of its goal keeps paying until it finds a way in, and a 10 % dead zone on the
# speed excess, so that the exploration noise on the velocity (~0.06 per axis) no longer pushes
# the deterministic cruise speed ~20 % below v_max (the vehicle caps setpoints at v_max anyway).
REWARD_V2 = dict(REWARD, c_t=0.05, v_tol=0.1)
# The safety filter's margin (bridge/src/safety.rs `filter`): toward a neighbour (centre to
# centre) or an obstacle surface at clearance c it lets the vehicle close at most at
# brakeable_speed(c - alpha_safe): with fleet.toml's brake 1.5 m/s^2, reaction 0.3 s and 10 m per
# unit, v*0.3 + v^2/0.3 = c - alpha_safe, so 0.05 units beyond alpha_safe still lets it close at
# ~0.09 units/s (~30 % of v_max) and at alpha_safe nothing closes. Passing between two discs needs
# alpha_safe from both, i.e. a gap (centre of one to the surface of the other) >= 2 alpha_safe.
SEP_MARGIN = 0.05
# Recipe v3 (README "Recipe v3"): v2 with a smaller time penalty and the separation kept by the
# policy itself: V_i = -(c_sep * sum max(0, alpha_safe + SEP_MARGIN - d)/alpha_safe
#                        + c_viol * #{d < alpha_safe}) over neighbours (centre distance) and
# obstacle surfaces, not paid by an agent within goal_radius of its goal (where it has to be).
REWARD_V3 = dict(REWARD_V2, c_t=0.03, c_sep=1.0, c_viol=2.0, sep_margin=SEP_MARGIN)


def _rand_uniform(shape, lo, hi, device):
    return lo + (hi - lo) * torch.rand(shape, device=device)


def assigned_goals(goal_all, assign):
    return torch.gather(goal_all, 1, assign.unsqueeze(-1).expand(-1, -1, 2))


def compute_obs(pos, vel, goals, obst, eta):
    """Batched observation, torch. pos, vel, goals [B, n, 2]; obst [B, m, 3]; eta [B, 6] or
    [B, n, 6]. Returns [B, n, 50]."""
    B, n, _ = pos.shape
    m = obst.shape[1]
    dev, dt = pos.device, pos.dtype
    out = torch.zeros(B, n, OBS_DIM, device=dev, dtype=dt)
    out[..., 0:2] = goals - pos
    out[..., 2:4] = pos
    out[..., 4:6] = vel
    # agents
    rel = pos.unsqueeze(1) - pos.unsqueeze(2)            # [B, i, j, 2] = p_j - p_i
    rv = vel.unsqueeze(1) - vel.unsqueeze(2)             # v_j - v_i
    d = torch.linalg.vector_norm(rel, dim=-1)            # [B, i, j]
    eye = torch.eye(n, dtype=torch.bool, device=dev).unsqueeze(0)
    valid = (d <= R_SENSE) & ~eye
    key = torch.where(valid, d, torch.full_like(d, float("inf")))
    _, order = torch.sort(key, dim=-1, stable=True)
    order = order[..., :K_AGENTS]                         # [B, i, K]
    ka = order.shape[-1]
    g_rel = torch.gather(rel, 2, order.unsqueeze(-1).expand(-1, -1, -1, 2))
    g_rv = torch.gather(rv, 2, order.unsqueeze(-1).expand(-1, -1, -1, 2))
    g_d = torch.gather(d, 2, order)
    g_m = torch.gather(valid, 2, order).to(dt)           # [B, i, K]
    slots = torch.cat([g_rel, g_rv, g_m.unsqueeze(-1)], dim=-1) * g_m.unsqueeze(-1)
    out[..., 6:6 + 5 * ka] = slots.reshape(B, n, 5 * ka)
    closing = torch.clamp(-(g_rv * g_rel).sum(-1), min=0.0)
    nz = (g_d > 0) & (g_m > 0)
    safe_d = torch.where(nz, g_d, torch.ones_like(g_d))
    mag = closing / (safe_d ** 3 + CAV_EPS)
    cav = torch.where(nz.unsqueeze(-1), mag.unsqueeze(-1) * (-g_rel) / safe_d.unsqueeze(-1),
                      torch.zeros_like(g_rel)).sum(2)
    out[..., 42:44] = cav
    # obstacles
    relc = obst[:, None, :, :2] - pos.unsqueeze(2)       # [B, i, k, 2]
    rad = obst[:, None, :, 2].expand(B, n, m)
    sd = torch.linalg.vector_norm(relc, dim=-1) - rad
    ov = sd <= R_SENSE
    key = torch.where(ov, sd, torch.full_like(sd, float("inf")))
    _, order = torch.sort(key, dim=-1, stable=True)
    order = order[..., :K_OBSTACLES]
    ko = order.shape[-1]
    o_rel = torch.gather(relc, 2, order.unsqueeze(-1).expand(-1, -1, -1, 2))
    o_r = torch.gather(rad, 2, order)
    o_m = torch.gather(ov, 2, order).to(dt)
    oslots = torch.cat([o_rel, o_r.unsqueeze(-1), o_m.unsqueeze(-1)], dim=-1) * o_m.unsqueeze(-1)
    out[..., 26:26 + 4 * ko] = oslots.reshape(B, n, 4 * ko)
    if eta.dim() == 2:
        eta = eta.unsqueeze(1).expand(B, n, eta.shape[-1])
    out[..., 44:50] = eta
    return out


def sample_layouts(nb, radii, device, edge_frac=0.5, tries=256):
    """nb layouts: obstacle centres [nb, 8, 2] for the given radii [8], starts and goals [nb, 5, 2].

    Half of them (edge_frac) like sim::random_fleet::random_fleet (obstacles in the middle 60 % of the
    width, starts on the west edge, goals on the east edge) rotated by k*90 deg; the rest uniform in
    [-1.3, 1.3]^2. Rejection sampling with `tries` candidates per item; if no candidate of an
    environment satisfies the constraints the one with the largest clearance is taken.
    """
    edge = torch.rand(nb, device=device) < edge_frac
    e = edge.unsqueeze(-1)

    def box(lo_e, hi_e, lo_u, hi_u):
        lo = torch.where(e, torch.tensor(lo_e, device=device), torch.tensor(lo_u, device=device))
        hi = torch.where(e, torch.tensor(hi_e, device=device), torch.tensor(hi_u, device=device))
        return lo, hi                                     # [nb, 2]

    o_lo, o_hi = box([-0.9, -1.2], [0.9, 1.2], [-1.3, -1.3], [1.3, 1.3])
    s_lo, s_hi = box([-1.35, -1.2], [-1.05, 1.2], [-1.3, -1.3], [1.3, 1.3])
    g_lo, g_hi = box([1.05, -1.2], [1.35, 1.2], [-1.3, -1.3], [1.3, 1.3])

    def cand(lo, hi):
        u = torch.rand(nb, tries, 2, device=device)
        return lo.unsqueeze(1) + (hi - lo).unsqueeze(1) * u  # [nb, T, 2]

    def pick(c, clearance):
        """clearance [nb, T] > 0 means valid; first valid, else the best."""
        valid = clearance > 0
        first = torch.argmax(valid.to(torch.int8), dim=1)
        best = torch.argmax(clearance, dim=1)
        idx = torch.where(valid.any(1), first, best)
        return c[torch.arange(nb, device=device), idx]

    centres = []
    for k in range(N_OBSTACLES):
        c = cand(o_lo, o_hi)
        if k == 0:
            clr = torch.ones(nb, tries, device=device)
        else:
            prev = torch.stack(centres, 1)                # [nb, k, 2]
            dd = torch.linalg.vector_norm(c.unsqueeze(2) - prev.unsqueeze(1), dim=-1)
            clr = (dd - radii[k] - radii[:k] - OBST_GAP).min(-1).values
        centres.append(pick(c, clr))
    centres = torch.stack(centres, 1)                     # [nb, 8, 2]

    def points(lo, hi):
        pts = []
        for _ in range(N_AGENTS):
            c = cand(lo, hi)
            dd = torch.linalg.vector_norm(c.unsqueeze(2) - centres.unsqueeze(1), dim=-1)
            clr = (dd - radii - KEEP).min(-1).values
            if pts:
                prev = torch.stack(pts, 1)
                dp = torch.linalg.vector_norm(c.unsqueeze(2) - prev.unsqueeze(1), dim=-1)
                clr = torch.minimum(clr, (dp - SPACING).min(-1).values)
            pts.append(pick(c, clr))
        return torch.stack(pts, 1)

    starts = points(s_lo, s_hi)
    goals = points(g_lo, g_hi)
    # rotate the edge layouts by a random multiple of 90 degrees
    k = torch.randint(0, 4, (nb,), device=device)
    k = torch.where(edge, k, torch.zeros_like(k))
    ang = k.to(torch.float32) * (math.pi / 2)
    cs, sn = torch.cos(ang).round(), torch.sin(ang).round()
    rot = torch.stack([torch.stack([cs, -sn], -1), torch.stack([sn, cs], -1)], -2)  # [nb,2,2]

    def R(x):
        return torch.einsum("bij,bnj->bni", rot, x)

    return R(centres), R(starts), R(goals)


def park_on_goals(starts, goals, p_episode):
    """In a share p_episode of the layouts, 1 or 2 random agents start on their own goal (parked,
    as a UAV that arrived early holds there), so that the others learn to slot in beside a
    hovering neighbour. An agent is parked only if its goal keeps SPACING from every other start.
    Returns (starts, parked [nb, 5] bool)."""
    nb, n, _ = starts.shape
    dev = starts.device
    ep = torch.rand(nb, device=dev) < p_episode
    k = torch.randint(1, 3, (nb,), device=dev)                        # 1 or 2 agents
    rank = torch.argsort(torch.rand(nb, n, device=dev), dim=1).argsort(dim=1)
    want = ep.unsqueeze(-1) & (rank < k.unsqueeze(-1))
    d = torch.linalg.vector_norm(goals.unsqueeze(2) - starts.unsqueeze(1), dim=-1)  # [nb, i, j]
    eye = torch.eye(n, dtype=torch.bool, device=dev).unsqueeze(0)
    d = torch.where(eye, torch.full_like(d, float("inf")), d)
    ok = (d > SPACING).all(-1)
    parked = want & ok
    starts = torch.where(parked.unsqueeze(-1), goals, starts)
    return starts, parked


def place_gap(centres, radii, starts, goals, alpha_safe, p_episode, tries=12):
    """In a share p_episode of the layouts, a failed agent f sits in a narrow gap between an
    obstacle and the straight line of another agent j from its start to its goal (the lost-UAV
    case that v2 pushed into): f at P + delta*n, P at a fraction u in [0.35, 0.65] of j's line, n
    the unit normal toward the obstacle, |delta| <= 0.03; the obstacle nearest to P is moved so
    that its surface is w from f, w = alpha_safe * U[1.0, 1.9] (narrower than the 2 alpha_safe the
    filter needs: j has to go round f's other side) in 80 % of the gap episodes, else
    alpha_safe * U[2.4, 3.2] (passable with margin). A candidate is kept only if the moved obstacle
    keeps OBST_GAP from the others and KEEP from every start and goal, f keeps SPACING from every
    other start and every goal and 0.45 from every other obstacle surface (a way round), and both
    stay 0.3 inside the arena; `tries` candidates per layout (the first that fits), else no gap.
    alpha_safe [nb]. Returns (centres, starts, failed [nb] long (-1: none), victim [nb] long)."""
    nb, n, _ = starts.shape
    m = centres.shape[1]
    dev = starts.device
    ar = torch.arange(nb, device=dev)
    want = torch.rand(nb, device=dev) < p_episode
    done = torch.zeros(nb, dtype=torch.bool, device=dev)
    out_c, out_s = centres.clone(), starts.clone()
    failed = torch.full((nb,), -1, dtype=torch.long, device=dev)
    victim = torch.full((nb,), -1, dtype=torch.long, device=dev)
    for _ in range(tries):
        j = torch.randint(0, n, (nb,), device=dev)
        f = (j + torch.randint(1, n, (nb,), device=dev)) % n
        s, g = starts[ar, j], goals[ar, j]
        e = g - s
        e = e / torch.linalg.vector_norm(e, dim=-1, keepdim=True).clamp(min=1e-6)
        side = torch.where(torch.rand(nb, device=dev) < 0.5, 1.0, -1.0).unsqueeze(-1)
        nrm = torch.stack([-e[:, 1], e[:, 0]], -1) * side
        u = _rand_uniform((nb, 1), 0.35, 0.65, dev)
        P = s + u * (g - s)
        F = P + nrm * _rand_uniform((nb, 1), -0.03, 0.03, dev)
        narrow = torch.rand(nb, device=dev) < 0.8
        w = alpha_safe * torch.where(narrow, _rand_uniform((nb,), 1.0, 1.9, dev),
                                     _rand_uniform((nb,), 2.4, 3.2, dev))
        k = torch.argmin(torch.linalg.vector_norm(centres - P.unsqueeze(1), dim=-1), dim=1)
        rk = radii[k]
        O = F + nrm * (w + rk).unsqueeze(-1)
        other = torch.ones(nb, m, dtype=torch.bool, device=dev)
        other[ar, k] = False
        do = torch.linalg.vector_norm(centres - O.unsqueeze(1), dim=-1) - radii - rk.unsqueeze(-1)
        ok = torch.where(other, do >= OBST_GAP, True).all(1)
        pts = torch.cat([starts, goals], 1)                              # [nb, 2n, 2]
        keep_pts = torch.ones(nb, 2 * n, dtype=torch.bool, device=dev)
        keep_pts[ar, f] = False                                          # f's start moves to F
        dp = torch.linalg.vector_norm(pts - O.unsqueeze(1), dim=-1) - rk.unsqueeze(-1)
        ok &= torch.where(keep_pts, dp >= KEEP, True).all(1)
        df = torch.linalg.vector_norm(pts - F.unsqueeze(1), dim=-1)
        ok &= torch.where(keep_pts, df >= SPACING, True).all(1)
        dfo = torch.linalg.vector_norm(centres - F.unsqueeze(1), dim=-1) - radii
        ok &= torch.where(other, dfo >= 0.45, True).all(1)
        ok &= (F.abs().amax(-1) <= ARENA - 0.3) & ((O.abs() + rk.unsqueeze(-1)).amax(-1) <= ARENA)
        take = want & ~done & ok
        if take.any():
            b = torch.nonzero(take).flatten()
            out_c[b, k[b]] = O[b]
            out_s[b, f[b]] = F[b]
            failed[b], victim[b] = f[b], j[b]
            done |= take
    return out_c, out_s, failed, victim


def optimal_assignment(pos, goal_all, alive):
    """Travel-distance-optimal assignment of the alive agents among all goals (one env).
    pos [n,2], goal_all [n,2], alive [n] bool -> assign [n] long; failed agents get the left-over
    goals in index order (they never fly to them)."""
    from scipy.optimize import linear_sum_assignment
    n = pos.shape[0]
    alive_idx = [i for i in range(n) if bool(alive[i])]
    cost = torch.cdist(pos[alive_idx].double(), goal_all.double()).cpu().numpy()   # [na, n]
    rows, cols = linear_sum_assignment(cost)
    assign = torch.empty(n, dtype=torch.long)
    used = set()
    for r, c in zip(rows, cols):
        assign[alive_idx[r]] = int(c)
        used.add(int(c))
    left = [g for g in range(n) if g not in used]
    for i in range(n):
        if not bool(alive[i]):
            assign[i] = left.pop(0)
    return assign


class LaeiNavScenario(BaseScenario):
    def make_world(self, batch_dim, device, **kwargs):
        self.fixed_eta = kwargs.pop("fixed_eta", False)
        self.eta_default = torch.tensor(kwargs.pop("eta_default", ETA_DEFAULT), device=device)
        self.reassign = kwargs.pop("reassign", False)
        self.p_reassign = kwargs.pop("p_reassign", 0.05)
        self.failures = kwargs.pop("failures", False)
        self.p_failure = kwargs.pop("p_failure", 0.3)
        self.fail_window = kwargs.pop("fail_window", (10, 150))
        self.edge_frac = kwargs.pop("edge_frac", 0.5)
        self.reward_cfg = dict(kwargs.pop("reward", REWARD))
        # share of the episodes flown at eta = eta_default (the deployed guidance) when eta is
        # otherwise sampled; share of the episodes where 1-2 agents start parked on their goals
        self.p_default_eta = kwargs.pop("p_default_eta", 0.0)
        self.p_parked = kwargs.pop("p_parked", 0.0)
        # share of the episodes with a failed agent in a narrow obstacle gap (place_gap)
        self.p_gap = kwargs.pop("p_gap", 0.0)
        assert not kwargs, f"unknown scenario kwargs {kwargs}"
        world = World(batch_dim, device, dt=PHYSICS["dt"], substeps=PHYSICS["substeps"],
                      drag=PHYSICS["drag"], collision_force=PHYSICS["collision_force"],
                      contact_margin=PHYSICS["contact_margin"])
        for i in range(N_AGENTS):
            world.add_agent(Agent(name=f"agent_{i}", shape=Sphere(PHYSICS["agent_radius"]),
                                  collide=True, mass=PHYSICS["mass"], u_range=PHYSICS["u_range"],
                                  u_multiplier=PHYSICS["u_multiplier"], color=Color.BLUE))
        for k in range(N_OBSTACLES):
            world.add_landmark(Landmark(name=f"obstacle_{k}", shape=Sphere(0.1), collide=True,
                                        movable=False, rotatable=False, color=Color.BLACK))
        B = batch_dim
        z = lambda *s, dtype=torch.float32: torch.zeros(*s, device=device, dtype=dtype)
        self.goal_all = z(B, N_AGENTS, 2)
        self.assign = torch.arange(N_AGENTS, device=device).repeat(B, 1)
        self.eta = self.eta_default.repeat(B, 1)
        self.alive = torch.ones(B, N_AGENTS, dtype=torch.bool, device=device)
        self.fail_step = torch.full((B,), -1, dtype=torch.long, device=device)
        self.fail_agent = torch.zeros(B, dtype=torch.long, device=device)
        self.pin = z(B, N_AGENTS, 2)
        self.t = torch.zeros(B, dtype=torch.long, device=device)
        self.prev_dist = z(B, N_AGENTS)
        self.arrived = torch.zeros(B, N_AGENTS, dtype=torch.bool, device=device)
        self.rew = z(B, N_AGENTS)
        self.terms = {k: z(B, N_AGENTS) for k in ("D", "G", "C", "S", "T", "V")}
        self.contacts = z(B, N_AGENTS)
        self.n_reassign = torch.zeros(B, dtype=torch.long, device=device)
        self.gap_failed = torch.full((B,), -1, dtype=torch.long, device=device)
        self.gap_victim = torch.full((B,), -1, dtype=torch.long, device=device)
        self.radii = torch.full((N_OBSTACLES,), 0.1, device=device)
        self._obs = None
        return world

    # ---- state helpers ----
    def positions(self):
        return torch.stack([a.state.pos for a in self.world.agents], 1)

    def velocities(self):
        return torch.stack([a.state.vel for a in self.world.agents], 1)

    def obstacles(self):
        c = torch.stack([l.state.pos for l in self.world.landmarks], 1)
        r = self.radii.view(1, -1, 1).expand(c.shape[0], -1, 1)
        return torch.cat([c, r], -1)

    def goals(self):
        return assigned_goals(self.goal_all, self.assign)

    def set_radii(self, radii):
        self.radii = torch.as_tensor(radii, dtype=torch.float32, device=self.world.device)
        for l, r in zip(self.world.landmarks, self.radii.tolist()):
            l.shape._radius = float(r)

    def set_state(self, positions, velocities, goals, obstacles, eta, env_index=None):
        """Put an explicit state into env `env_index` (None: all). obstacles rows (x, y, r); the
        radii are shared by all envs (a VMAS shape has one radius)."""
        dev = self.world.device
        f = lambda x: torch.as_tensor(x, dtype=torch.float32, device=dev)
        positions, velocities, goals, obstacles, eta = map(f, (positions, velocities, goals,
                                                               obstacles, eta))
        self.set_radii(obstacles[:, 2])
        for i, a in enumerate(self.world.agents):
            a.set_pos(positions[i], batch_index=env_index)
            a.set_vel(velocities[i], batch_index=env_index)
        for k, l in enumerate(self.world.landmarks):
            l.set_pos(obstacles[k, :2], batch_index=env_index)
        sel = slice(None) if env_index is None else env_index
        self.goal_all[sel] = goals
        self.assign[sel] = torch.arange(N_AGENTS, device=dev)
        self.eta[sel] = eta
        self.prev_dist[sel] = torch.linalg.vector_norm(goals - positions, dim=-1)
        self._obs = None

    # ---- VMAS API ----
    def reset_world_at(self, env_index=None):
        dev = self.world.device
        if env_index is None:
            idx = torch.arange(self.world.batch_dim, device=dev)
            self.set_radii(_rand_uniform((N_OBSTACLES,), *OBST_R_RANGE, dev))
        else:
            idx = torch.tensor([env_index], device=dev)
        nb = idx.numel()
        centres, starts, goals = sample_layouts(nb, self.radii, dev, self.edge_frac)
        parked = torch.zeros(nb, N_AGENTS, dtype=torch.bool, device=dev)
        if self.p_parked > 0:
            starts, parked = park_on_goals(starts, goals, self.p_parked)
        self.goal_all[idx] = goals
        self.assign[idx] = torch.arange(N_AGENTS, device=dev)
        if self.fixed_eta:
            self.eta[idx] = self.eta_default
        else:
            lo = torch.tensor([ETA_RANGES[f][0] for f in ETA_FIELDS], device=dev)
            hi = torch.tensor([ETA_RANGES[f][1] for f in ETA_FIELDS], device=dev)
            eta = lo + (hi - lo) * torch.rand(nb, 6, device=dev)
            if self.p_default_eta > 0:
                dflt = torch.rand(nb, device=dev) < self.p_default_eta
                eta = torch.where(dflt.unsqueeze(-1), self.eta_default.expand(nb, 6), eta)
            self.eta[idx] = eta
        # (the state is written after eta is drawn: same random draws as before for v1/v2)
        gap_f = torch.full((nb,), -1, dtype=torch.long, device=dev)
        gap_v = gap_f.clone()
        if self.p_gap > 0:
            centres, starts, gap_f, gap_v = place_gap(centres, self.radii, starts, goals,
                                                      self.eta[idx, 0], self.p_gap)
        for i, a in enumerate(self.world.agents):
            pos = a.state.pos.clone()
            pos[idx] = starts[:, i]
            a.state.pos = pos
            vel = a.state.vel.clone()
            vel[idx] = 0.0
            a.state.vel = vel
        for k, l in enumerate(self.world.landmarks):
            pos = l.state.pos.clone()
            pos[idx] = centres[:, k]
            l.state.pos = pos
        self.alive[idx] = True
        if self.failures:
            fails = torch.rand(nb, device=dev) < self.p_failure
            step = torch.randint(self.fail_window[0], self.fail_window[1], (nb,), device=dev)
            self.fail_step[idx] = torch.where(fails, step, torch.full_like(step, -1))
            self.fail_agent[idx] = torch.randint(0, N_AGENTS, (nb,), device=dev)
        else:
            self.fail_step[idx] = -1
        # gap episodes: f has failed before the start (frozen, non-acting, keeps its own unused
        # goal, so the others keep theirs and j's line stays through the gap); no further failure
        self.gap_failed[idx], self.gap_victim[idx] = gap_f, gap_v
        g_on = gap_f >= 0
        if g_on.any():
            b, fb = idx[g_on], gap_f[g_on]
            self.alive[b, fb] = False
            self.pin[b, fb] = starts[g_on, fb]
            self.fail_step[b] = -1
        self.t[idx] = 0
        self.prev_dist[idx] = torch.linalg.vector_norm(goals - starts, dim=-1)
        self.arrived[idx] = parked          # a parked agent gets no arrival bonus for it
        self.rew[idx] = 0.0
        self.contacts[idx] = 0.0
        self.n_reassign[idx] = 0
        self._obs = None

    def process_action(self, agent):
        i = self.world.agents.index(agent)
        agent.action.u = agent.action.u * self.alive[:, i:i + 1].to(agent.action.u.dtype)

    def post_step(self):
        dev = self.world.device
        pos, vel = self.positions(), self.velocities()
        dead = ~self.alive
        if dead.any():      # failed agents stay where they failed, with zero velocity
            pos = torch.where(dead.unsqueeze(-1), self.pin, pos)
            vel = torch.where(dead.unsqueeze(-1), torch.zeros_like(vel), vel)
            self._write_state(pos, vel)
        self._compute_reward(pos, vel)
        self.t += 1
        # failure events
        ev = (self.fail_step == self.t) & self.alive.all(1)
        if ev.any():
            for b in torch.nonzero(ev).flatten().tolist():
                f = int(self.fail_agent[b])
                self.alive[b, f] = False
                self.pin[b, f] = pos[b, f]
                vel[b, f] = 0.0
                self.assign[b] = optimal_assignment(pos[b], self.goal_all[b], self.alive[b]).to(dev)
            self._write_state(pos, vel)
            self.arrived[ev] = False
        # in-the-loop pairwise goal exchange
        if self.reassign:
            self._pairwise_exchange(pos)
        self.prev_dist = torch.linalg.vector_norm(self.goals() - pos, dim=-1)
        self._obs = None

    def _write_state(self, pos, vel):
        for i, a in enumerate(self.world.agents):
            a.state.pos = pos[:, i].contiguous()
            a.state.vel = vel[:, i].contiguous()

    def _pairwise_exchange(self, pos):
        dev = self.world.device
        B = pos.shape[0]
        run = torch.rand(B, device=dev) < self.p_reassign
        if not run.any():
            return
        tau = self.eta[:, 4]
        for i, j in itertools.combinations(range(N_AGENTS), 2):
            g = self.goals()
            dij = lambda a, gg: torch.linalg.vector_norm(pos[:, a] - g[:, gg], dim=-1)
            swap = run & self.alive[:, i] & self.alive[:, j] & (
                dij(i, j) + dij(j, i) + tau < dij(i, i) + dij(j, j))
            if swap.any():
                ai, aj = self.assign[:, i].clone(), self.assign[:, j].clone()
                self.assign[:, i] = torch.where(swap, aj, ai)
                self.assign[:, j] = torch.where(swap, ai, aj)
                self.arrived[swap, i] = False
                self.arrived[swap, j] = False
                self.n_reassign += swap.long()

    def _compute_reward(self, pos, vel):
        RW = self.reward_cfg
        a_safe, a_avoid, v_max = self.eta[:, 0:1], self.eta[:, 1:2], self.eta[:, 2:3]
        r_a = PHYSICS["agent_radius"]
        g = self.goals()
        dist = torch.linalg.vector_norm(g - pos, dim=-1)                 # [B, n]
        D = self.prev_dist - dist
        on = dist < GOAL_RADIUS
        first = on & ~self.arrived
        self.arrived |= on
        G = RW["goal_bonus"] * first.float() + RW["hold_bonus"] * on.float()
        dd = torch.linalg.vector_norm(pos.unsqueeze(1) - pos.unsqueeze(2), dim=-1)
        eye = torch.eye(N_AGENTS, dtype=torch.bool, device=pos.device).unsqueeze(0)
        dd = torch.where(eye, torch.full_like(dd, 1e9), dd)
        obst = self.obstacles()
        do = torch.linalg.vector_norm(pos.unsqueeze(2) - obst[:, None, :, :2], dim=-1)
        surf = do - obst[:, None, :, 2]                                  # centre to surface
        contacts = (dd < 2 * r_a).float().sum(-1) + (surf < r_a).float().sum(-1)
        C = -contacts
        short = (torch.clamp(a_safe.unsqueeze(-1) - dd, min=0).sum(-1)
                 + torch.clamp(a_safe.unsqueeze(-1) - surf, min=0).sum(-1)) / a_safe
        speed = torch.linalg.vector_norm(vel, dim=-1)
        excess = torch.clamp(speed - (1.0 + RW["v_tol"]) * v_max, min=0) / v_max
        outside = torch.clamp(pos.abs() - ARENA, min=0).amax(-1)
        out = (outside > 0).float() + outside
        S = -(a_avoid * short) - excess - out
        T = -(~on).float()
        rew = (RW["c_d"] * D + RW["c_g"] * G + RW["c_c"] * C + RW["c_s"] * S + RW["c_t"] * T)
        V = torch.zeros_like(rew)
        if RW.get("c_sep", 0.0) > 0 or RW.get("c_viol", 0.0) > 0:
            keep = a_safe.unsqueeze(-1) + RW["sep_margin"]
            short_m = (torch.clamp(keep - dd, min=0).sum(-1)
                       + torch.clamp(keep - surf, min=0).sum(-1)) / a_safe
            viol = ((dd < a_safe.unsqueeze(-1)).float().sum(-1)
                    + (surf < a_safe.unsqueeze(-1)).float().sum(-1))
            V = -(RW["c_sep"] * short_m + RW["c_viol"] * viol) * (~on).float()
            rew = rew + V
        alive = self.alive.float()
        self.rew = rew * alive
        for k, v in (("D", D), ("G", G), ("C", C), ("S", S), ("T", T), ("V", V)):
            self.terms[k] = v * alive
        self.contacts = contacts * alive

    def all_obs(self):
        if self._obs is None:
            self._obs = compute_obs(self.positions(), self.velocities(), self.goals(),
                                    self.obstacles(), self.eta)
        return self._obs

    def observation(self, agent):
        return self.all_obs()[:, self.world.agents.index(agent)]

    def reward(self, agent):
        return self.rew[:, self.world.agents.index(agent)]

    def done(self):
        return torch.zeros(self.world.batch_dim, dtype=torch.bool, device=self.world.device)

    def info(self, agent):
        i = self.world.agents.index(agent)
        dist = torch.linalg.vector_norm(self.goals()[:, i] - agent.state.pos, dim=-1)
        return {"on_goal": (dist < GOAL_RADIUS).float(), "alive": self.alive[:, i].float(),
                "contacts": self.contacts[:, i]}


def make_env(num_envs, seed, device="cpu", **kwargs):
    import vmas
    return vmas.make_env(LaeiNavScenario(), num_envs=num_envs, device=device,
                         continuous_actions=True, seed=seed, clamp_actions=True, max_steps=None,
                         **kwargs)

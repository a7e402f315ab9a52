"""Networks and running observation normalisation for the compact MAPPO."""
import torch
import torch.nn as nn

from obs_ref import ACT_DIM, N_AGENTS, OBS_DIM

OBS_CLIP = 10.0


class Actor(nn.Module):
    """Shared actor 50 -> 128 -> 128 -> 2 (tanh hidden); Gaussian, state-independent log-std."""

    def __init__(self, hidden=128, log_std=-0.5):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(OBS_DIM, hidden), nn.Tanh(),
                                 nn.Linear(hidden, hidden), nn.Tanh(),
                                 nn.Linear(hidden, ACT_DIM))
        self.log_std = nn.Parameter(torch.full((ACT_DIM,), float(log_std)))
        for m in self.net:
            if isinstance(m, nn.Linear):
                nn.init.orthogonal_(m.weight, 2 ** 0.5)
                nn.init.zeros_(m.bias)
        nn.init.orthogonal_(self.net[-1].weight, 0.01)

    def forward(self, x):          # deterministic mean (what policy.onnx computes)
        return self.net(x)

    def dist(self, x):
        mean = self.net(x)
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))


class Critic(nn.Module):
    """Centralised critic: all agents' normalised observations + alive mask -> one value each."""

    def __init__(self, hidden=128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(N_AGENTS * OBS_DIM + N_AGENTS, hidden), nn.Tanh(),
                                 nn.Linear(hidden, hidden), nn.Tanh(),
                                 nn.Linear(hidden, N_AGENTS))
        for m in self.net:
            if isinstance(m, nn.Linear):
                nn.init.orthogonal_(m.weight, 2 ** 0.5)
                nn.init.zeros_(m.bias)
        nn.init.orthogonal_(self.net[-1].weight, 1.0)

    def forward(self, obs_n, alive):   # obs_n [..., 5, 50], alive [..., 5]
        x = torch.cat([obs_n.flatten(-2), alive.float()], -1)
        return self.net(x)


class RunningNorm:
    """Running mean/var (parallel Welford). std of a (near) constant feature is 1."""

    def __init__(self, dim=OBS_DIM):
        self.mean = torch.zeros(dim, dtype=torch.float64)
        self.var = torch.ones(dim, dtype=torch.float64)
        self.count = 1e-4

    def update(self, x):
        x = x.reshape(-1, x.shape[-1]).double()
        bm, bv, bc = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = bm - self.mean
        tot = self.count + bc
        self.mean = self.mean + delta * bc / tot
        m2 = self.var * self.count + bv * bc + delta ** 2 * self.count * bc / tot
        self.var = m2 / tot
        self.count = tot

    def std(self):
        return torch.where(self.var < 1e-6, torch.ones_like(self.var), self.var.sqrt())

    def frozen(self):
        return self.mean.clone(), self.std().clone()

    @staticmethod
    def apply(x, mean, std, clip=OBS_CLIP):
        return torch.clamp((x - mean.to(x.dtype)) / std.to(x.dtype), -clip, clip)

    def state_dict(self):
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, d):
        self.mean, self.var, self.count = d["mean"], d["var"], d["count"]

"""Running mean/std normaliser of observations and goals (Baselines HER's ``Normalizer``)."""

from __future__ import annotations

import torch
from torch import nn


class RunningNormalizer(nn.Module):
    """Running mean/std over a feature vector: ``clip((x - mean) / max(std, eps), +-clip)``.

    Statistics are buffers (saved in ``state_dict``), updated only through :meth:`update`,
    so a target network that shares this module never polyak-averages them.
    """

    def __init__(self, size: int, eps: float = 0.01, clip: float = 5.0) -> None:
        super().__init__()
        self.eps, self.clip = eps, clip
        self.register_buffer("sum", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("sumsq", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("std", torch.ones(size))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Accumulate a batch ``[..., size]`` and recompute mean/std."""
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        self.sum += x.sum(0)
        self.sumsq += x.pow(2).sum(0)
        self.count += x.shape[0]
        mean = self.sum / self.count
        var = (self.sumsq / self.count - mean.pow(2)).clamp_min(self.eps**2)
        self.mean.copy_(mean)
        self.std.copy_(var.sqrt())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).clamp(-self.clip, self.clip)


class ObsGoalNormalizer(nn.Module):
    """Maps ``(observation, goal)`` to the network input ``[norm(clip(o)), norm(clip(g))]``."""

    def __init__(
        self, obs_dim: int, goal_dim: int, eps: float = 0.01, clip: float = 5.0, clip_obs: float = 200.0
    ) -> None:
        super().__init__()
        self.clip_obs = clip_obs
        self.obs = RunningNormalizer(obs_dim, eps, clip)
        self.goal = RunningNormalizer(goal_dim, eps, clip)

    @torch.no_grad()
    def update(self, observation: torch.Tensor, goal: torch.Tensor) -> None:
        self.obs.update(observation.clamp(-self.clip_obs, self.clip_obs))
        self.goal.update(goal.clamp(-self.clip_obs, self.clip_obs))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        o = self.obs(observation.clamp(-self.clip_obs, self.clip_obs))
        g = self.goal(goal.clamp(-self.clip_obs, self.clip_obs))
        return torch.cat([o, g], dim=-1)

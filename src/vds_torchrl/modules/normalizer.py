"""Running mean/std normaliser of observations and goals (Baselines HER's ``Normalizer``)."""

from __future__ import annotations

import torch
from torch import nn


class RunningNormalizer(nn.Module):
    """Running mean/std over a feature vector: ``clip((x - mean) / max(std, eps), +-clip)``.

    Statistics are buffers (saved in ``state_dict``), updated only through :meth:`update`,
    so a target network that shares this module never polyak-averages them.

    With ``num_members=K`` it holds K independent normalisers (stats ``[K, size]``, for the
    value ensemble): :meth:`update` takes per-member batches ``x[K, ..., size]`` and
    :meth:`forward` maps shared ``x[*batch, size]`` or per-member ``x[K, *batch, size]``
    inputs to ``[K, *batch, size]``.
    """

    def __init__(self, size: int, eps: float = 0.01, clip: float = 5.0, num_members: int | None = None) -> None:
        super().__init__()
        self.eps, self.clip, self.num_members = eps, clip, num_members
        lead = () if num_members is None else (num_members,)
        self.register_buffer("sum", torch.zeros(*lead, size, dtype=torch.float64))
        self.register_buffer("sumsq", torch.zeros(*lead, size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros(lead, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(*lead, size))
        self.register_buffer("std", torch.ones(*lead, size))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Accumulate a batch ``[..., size]`` (per member: ``[K, ..., size]``) and recompute mean/std."""
        if self.num_members is None:
            x = x.reshape(1, -1, x.shape[-1])
        elif x.shape[0] != self.num_members:
            raise ValueError(f"expected a leading member dim of {self.num_members}, got shape {tuple(x.shape)}")
        x = x.reshape(x.shape[0], -1, x.shape[-1]).to(torch.float64)
        lead = self.sum.shape[:-1]
        self.sum += x.sum(1).view(*lead, -1)
        self.sumsq += x.pow(2).sum(1).view(*lead, -1)
        self.count += x.shape[1]
        count = self.count.clamp_min(1.0).unsqueeze(-1)
        mean = self.sum / count
        var = (self.sumsq / count - mean.pow(2)).clamp_min(self.eps**2)
        self.mean.copy_(mean)
        self.std.copy_(var.sqrt())

    def forward(self, x: torch.Tensor, per_member: bool = False) -> torch.Tensor:
        mean, std = self.mean, self.std
        if self.num_members is not None:
            # broadcast the [K, size] stats over the batch dims of shared or per-member inputs
            view = (self.num_members,) + (1,) * (x.ndim - 1 - int(per_member)) + (x.shape[-1],)
            mean, std = mean.view(view), std.view(view)
        return ((x - mean) / std).clamp(-self.clip, self.clip)


class ObsGoalNormalizer(nn.Module):
    """Maps ``(observation, goal)`` to the network input ``[norm(clip(o)), norm(clip(g))]``.

    ``num_members=K`` gives K independent normalisers (see :class:`RunningNormalizer`).
    """

    def __init__(
        self,
        obs_dim: int,
        goal_dim: int,
        eps: float = 0.01,
        clip: float = 5.0,
        clip_obs: float = 200.0,
        num_members: int | None = None,
    ) -> None:
        super().__init__()
        self.clip_obs = clip_obs
        self.obs = RunningNormalizer(obs_dim, eps, clip, num_members)
        self.goal = RunningNormalizer(goal_dim, eps, clip, num_members)

    @torch.no_grad()
    def update(self, observation: torch.Tensor, goal: torch.Tensor) -> None:
        self.obs.update(observation.clamp(-self.clip_obs, self.clip_obs))
        self.goal.update(goal.clamp(-self.clip_obs, self.clip_obs))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor, per_member: bool = False) -> torch.Tensor:
        o = self.obs(observation.clamp(-self.clip_obs, self.clip_obs), per_member)
        g = self.goal(goal.clamp(-self.clip_obs, self.clip_obs), per_member)
        return torch.cat([o, g], dim=-1)

"""Value ensemble of VDS: K goal-conditioned Q-functions evaluated in one vectorised call.

Each member has the critic's architecture (:class:`~vds_torchrl.modules.networks.QNet`),
its own random initialisation, its own running obs/goal normaliser and its own target
network. The K members' parameters live stacked along a leading member dimension (a
``TensorDictParams`` built with ``TensorDict.from_modules``) and are run through
``torch.vmap`` over a parameter-free template of one member, so a forward costs one
batched call whatever K is.

Inputs are either *shared* by all members (``[*batch, dim]``: goal proposal, where every
member scores the same candidates) or *per member* (``[K, *batch, dim]``: training, where
each member gets its own minibatch); outputs are always ``[K, *batch, 1]``.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictParams
from torch import nn

from vds_torchrl.modules.networks import QNet


class StackedRunningNormalizer(nn.Module):
    """K independent running mean/std normalisers of one feature vector, stats stacked ``[K, size]``.

    Same arithmetic as :class:`~vds_torchrl.modules.normalizer.RunningNormalizer` (float64
    sums, ``std = sqrt(max(var, eps^2))``, output clipped to ``+-clip``), applied to all
    members at once by broadcasting over the member dimension.
    """

    def __init__(self, num_members: int, size: int, eps: float = 0.01, clip: float = 5.0) -> None:
        super().__init__()
        self.num_members, self.eps, self.clip = num_members, eps, clip
        self.register_buffer("sum", torch.zeros(num_members, size, dtype=torch.float64))
        self.register_buffer("sumsq", torch.zeros(num_members, size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros(num_members, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(num_members, size))
        self.register_buffer("std", torch.ones(num_members, size))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Accumulate per-member batches ``x[K, ..., size]`` (member ``e`` only sees ``x[e]``)."""
        if x.shape[0] != self.num_members:
            raise ValueError(f"expected a leading member dim of {self.num_members}, got shape {tuple(x.shape)}")
        x = x.reshape(self.num_members, -1, x.shape[-1]).to(torch.float64)
        self.sum += x.sum(1)
        self.sumsq += x.pow(2).sum(1)
        self.count += x.shape[1]
        count = self.count.clamp_min(1.0).unsqueeze(-1)
        mean = self.sum / count
        var = (self.sumsq / count - mean.pow(2)).clamp_min(self.eps**2)
        self.mean.copy_(mean)
        self.std.copy_(var.sqrt())

    def forward(self, x: torch.Tensor, per_member: bool = False) -> torch.Tensor:
        """Normalise ``x[*batch, size]`` (shared) or ``x[K, *batch, size]`` (per member) -> ``[K, *batch, size]``."""
        batch_ndim = x.ndim - 1 - int(per_member)
        view = (self.num_members,) + (1,) * batch_ndim + (x.shape[-1],)
        return ((x - self.mean.view(view)) / self.std.view(view)).clamp(-self.clip, self.clip)


class EnsembleObsGoalNormalizer(nn.Module):
    """Per-member ``[norm_e(clip(o)), norm_e(clip(g))]``, the ensemble's version of ``ObsGoalNormalizer``."""

    def __init__(
        self,
        num_members: int,
        obs_dim: int,
        goal_dim: int,
        eps: float = 0.01,
        clip: float = 5.0,
        clip_obs: float = 200.0,
    ) -> None:
        super().__init__()
        self.clip_obs = clip_obs
        self.obs = StackedRunningNormalizer(num_members, obs_dim, eps, clip)
        self.goal = StackedRunningNormalizer(num_members, goal_dim, eps, clip)

    @torch.no_grad()
    def update(self, observation: torch.Tensor, goal: torch.Tensor) -> None:
        """Per-member batches ``observation[K, ..., obs_dim]`` and ``goal[K, ..., goal_dim]``."""
        self.obs.update(observation.clamp(-self.clip_obs, self.clip_obs))
        self.goal.update(goal.clamp(-self.clip_obs, self.clip_obs))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor, per_member: bool = False) -> torch.Tensor:
        o = self.obs(observation.clamp(-self.clip_obs, self.clip_obs), per_member)
        g = self.goal(goal.clamp(-self.clip_obs, self.clip_obs), per_member)
        return torch.cat([o, g], dim=-1)


class EnsembleQFunction(nn.Module):
    """K independently initialised Q-functions ``Q_e(s, a, g)`` with own normalisers and targets.

    Args:
        obs_dim, goal_dim, action_dim: env dimensions.
        max_action: action scale (the critic sees ``u / max_u``).
        num_members: ensemble size K (>= 2: the disagreement of one member is always 0).
        hidden, layers: MLP shape, as the DDPG critic's.
        eps, clip, clip_obs: normaliser settings, as the agent's (``algo.normalizer``).

    Attributes:
        params: online parameters, a ``TensorDictParams`` with batch size ``[K]``.
        target_params: target parameters (buffers, same structure); only changed by
            :meth:`update_target` or a torchrl ``SoftUpdate`` of the ensemble loss.
        normalizer: the K running obs/goal normalisers; online and target nets of a
            member share it (as the DDPG critic and its target share the agent's).
    """

    def __init__(
        self,
        obs_dim: int,
        goal_dim: int,
        action_dim: int,
        max_action: float,
        num_members: int = 3,
        hidden: int = 256,
        layers: int = 3,
        eps: float = 0.01,
        clip: float = 5.0,
        clip_obs: float = 200.0,
    ) -> None:
        super().__init__()
        if num_members < 2:
            raise ValueError(f"an ensemble needs at least 2 members to disagree, got num_members={num_members}")
        self.num_members = num_members
        self.obs_dim, self.goal_dim, self.action_dim, self.max_action = obs_dim, goal_dim, action_dim, max_action
        self.hidden, self.layers = hidden, layers
        # K separately constructed nets: each draws its own initial weights from the RNG
        members = [QNet(obs_dim + goal_dim, action_dim, hidden, layers, max_action) for _ in range(num_members)]
        self.params = TensorDict.from_modules(*members, as_module=True)
        self.target_params = TensorDictParams(self.params.data.clone(), no_convert=True)
        # parameter-free template that vmap fills with one member's slice; kept out of
        # _modules so it is neither saved nor moved (its "meta" tensors are always replaced)
        self.__dict__["_template"] = copy.deepcopy(members[0]).to("meta")
        self.normalizer = EnsembleObsGoalNormalizer(num_members, obs_dim, goal_dim, eps, clip, clip_obs)

    def _member_forward(self, params: TensorDict, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        with params.to_module(self._template):
            return self._template(x, action)

    def forward(
        self,
        observation: torch.Tensor,
        goal: torch.Tensor,
        action: torch.Tensor,
        *,
        per_member: bool = False,
        target: bool = False,
    ) -> torch.Tensor:
        """``[K, *batch, 1]`` Q values of all members in one vectorised call.

        ``per_member=False``: inputs ``[*batch, dim]`` are scored by every member;
        ``per_member=True``: inputs ``[K, *batch, dim]``, member ``e`` scores slice ``e``.
        ``target=True`` uses the target parameters (normalisers are shared).
        """
        x = self.normalizer(observation, goal, per_member)  # always [K, *batch, in]
        if not per_member:
            action = action.expand(self.num_members, *action.shape)
        params = self.target_params if target else self.params
        # vmap is built per call (cheap) rather than cached, so copies of the module stay self-contained
        return torch.vmap(self._member_forward, in_dims=(0, 0, 0))(params, x, action)

    @torch.no_grad()
    def update_target(self, polyak: float) -> None:
        """``target = polyak * target + (1 - polyak) * online`` for all members, one fused lerp."""
        self.target_params.data.lerp_(self.params.data, 1.0 - polyak)

    def member(self, index: int, target: bool = False) -> QNet:
        """A standalone copy of member ``index``'s network (for inspection and reference checks)."""
        params = (self.target_params if target else self.params)[index].data
        device = next(iter(params.values(True, True))).device
        net = QNet(self.obs_dim + self.goal_dim, self.action_dim, self.hidden, self.layers, self.max_action).to(device)
        TensorDict.from_module(net).data.copy_(params)
        return net

    def extra_repr(self) -> str:
        return f"num_members={self.num_members}, obs_dim={self.obs_dim}, goal_dim={self.goal_dim}, action_dim={self.action_dim}"

"""Value ensemble of VDS: K goal-conditioned Q-functions evaluated in one vectorised call.

Each member has the critic's architecture (:class:`~vds_torchrl.modules.networks.QNet`),
its own random initialisation, its own running obs/goal normaliser and its own target
network. The K members' parameters live stacked along a leading member dimension (a
``TensorDictParams`` built with ``TensorDict.from_modules``), so a forward costs one
batched call whatever K is: a stacked ``baddbmm`` per layer (the member net is a plain
Linear/ReLU stack), or ``torch.vmap`` over a parameter-free template of one member for any
other architecture. The stacked form is ours because vmap lowers each Linear to a ``bmm`` plus a
separate bias ``add``: 1.2-1.35x slower in bf16 (a ``vds_light`` training cycle, a proposal).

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
from vds_torchrl.modules.normalizer import ObsGoalNormalizer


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
            a torchrl ``SoftUpdate`` of the ensemble loss (the curriculum's target update).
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
        self.normalizer = ObsGoalNormalizer(obs_dim, goal_dim, eps, clip, clip_obs, num_members=num_members)
        # the Linear layers in order, when the member is a plain Linear/ReLU stack (else None: vmap)
        mlp = list(self._template.mlp)
        plain = all(isinstance(m, (nn.Linear, nn.ReLU)) for m in mlp) and isinstance(mlp[-1], nn.Linear)
        self._linear_keys = [("mlp", str(i)) for i, m in enumerate(mlp) if isinstance(m, nn.Linear)] if plain else None

    def _member_forward(self, params: TensorDict, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        with params.to_module(self._template):
            return self._template(x, action)

    def _stacked_forward(self, params: TensorDict, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """QNet's forward for all members at once: ``[K, *batch, in]`` -> ``[K, *batch, 1]``, fp32."""
        h = torch.cat([x, action / self.max_action], dim=-1)
        batch = h.shape[1:-1]
        h = h.reshape(self.num_members, -1, h.shape[-1])
        last = len(self._linear_keys) - 1
        for i, key in enumerate(self._linear_keys):
            layer = params.get(key)
            h = torch.baddbmm(layer.get("bias").unsqueeze(1), h, layer.get("weight").transpose(1, 2))
            if i < last:
                h = torch.relu_(h)  # in place: the product's backward does not need its output
        return h.reshape(self.num_members, *batch, 1).float()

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
        if self._linear_keys is not None:
            return self._stacked_forward(params, x, action)
        # vmap is built per call (cheap) rather than cached, so copies of the module stay self-contained
        return torch.vmap(self._member_forward, in_dims=(0, 0, 0))(params, x, action)

    def member(self, index: int, target: bool = False) -> QNet:
        """A standalone copy of member ``index``'s network (for inspection and reference checks)."""
        params = (self.target_params if target else self.params)[index].data
        device = next(iter(params.values(True, True))).device
        net = QNet(self.obs_dim + self.goal_dim, self.action_dim, self.hidden, self.layers, self.max_action).to(device)
        TensorDict.from_module(net).data.copy_(params)
        return net

    def extra_repr(self) -> str:
        return f"num_members={self.num_members}, obs_dim={self.obs_dim}, goal_dim={self.goal_dim}, action_dim={self.action_dim}"

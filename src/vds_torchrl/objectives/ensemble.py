"""TD(0) loss of the VDS value ensemble, as a torchrl ``LossModule``.

Every member ``e`` regresses ``Q_e(s, a, g)`` onto
``clip(r + gamma * Q'_e(s', pi(s', g), g), -1/(1-gamma), 0)`` where ``Q'_e`` is the member's
own target network and ``pi`` the agent's *current* deterministic policy (normaliser +
actor, no exploration noise, no gradient): the ensemble estimates the value of the policy
being trained, so that its disagreement tracks that policy's frontier. The ensemble has
no actor of its own and never changes the agent.

Input batches have batch size ``[K, B]``: row ``e`` is member ``e``'s own minibatch, so
members see independently drawn data (one of the two sources of their diversity, the
other being their independent initialisation).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictParams
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.ensemble import EnsembleQFunction


class EnsembleTDLoss(LossModule):
    """Clipped TD(0) regression of all ensemble members on per-member minibatches.

    Args:
        ensemble: the :class:`~vds_torchrl.modules.ensemble.EnsembleQFunction`.
        policy: the agent's deterministic policy (reads observation and desired goal,
            writes the action); it is only called, never registered or trained here.
        gamma: discount.
        clip_return: clip targets to ``[-1/(1-gamma), 0]`` (Baselines' ``clip_return``).
        keys: tensordict key names.

    ``forward(td[K, B])`` returns ``loss_value`` (sum over members of each member's mean
    squared TD error, so each member's gradient is what it would get trained alone),
    ``loss_value_members`` ``[K]``, ``pred_value`` and ``target_value`` (means, detached).

    Target parameters are exposed as ``target_value_network_params`` next to
    ``value_network_params``, so torchrl's ``SoftUpdate(loss, eps=polyak)`` updates them
    (one fused lerp over the stacked parameters).
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (defaults from :data:`~vds_torchrl.keys.DEFAULT_KEYS`)."""

        observation: NestedKey = DEFAULT_KEYS.observation
        desired_goal: NestedKey = DEFAULT_KEYS.desired_goal
        action: NestedKey = DEFAULT_KEYS.action
        reward: NestedKey = DEFAULT_KEYS.reward
        terminated: NestedKey = DEFAULT_KEYS.terminated

    value_network: EnsembleQFunction
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(
        self,
        ensemble: EnsembleQFunction,
        policy: TensorDictModuleBase,
        *,
        gamma: float,
        clip_return: bool = True,
        keys: GoalKeys = DEFAULT_KEYS,
    ) -> None:
        super().__init__()
        self.value_network = ensemble
        # the same TensorDictParams objects as the ensemble's: the updater edits them in place
        self.value_network_params = ensemble.params
        self.target_value_network_params = ensemble.target_params
        self._has_update_associated["value_network"] = False
        # not a submodule: the agent's policy must not appear in this loss's parameters or state_dict
        self.__dict__["policy"] = policy
        self.gamma = float(gamma)
        self.clip_range = (-1.0 / (1.0 - gamma), 0.0) if clip_return else (-float("inf"), float("inf"))
        self.keys = keys
        self.set_keys(
            observation=keys.observation,
            desired_goal=keys.desired_goal,
            action=keys.action,
            reward=keys.reward,
            terminated=keys.terminated,
        )

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        # no separate value estimator: the target is computed in value_target
        pass

    def make_value_estimator(self, value_type=None, **hyperparams):
        raise NotImplementedError(f"{type(self).__name__} computes its own clipped TD(0) target")

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [
            k.observation,
            k.desired_goal,
            k.action,
            ("next", k.observation),
            ("next", k.reward),
            ("next", k.terminated),
        ]

    @property
    def out_keys(self) -> list[str]:
        return ["loss_value", "loss_value_members", "pred_value", "target_value"]

    @torch.no_grad()
    def value_target(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``[K, B, 1]`` clipped targets ``r + gamma * (1 - terminated) * Q'_e(s', pi(s', g), g)``."""
        k = self.tensor_keys
        next_td = tensordict.get("next")
        next_obs, goal = next_td.get(k.observation), tensordict.get(k.desired_goal)
        # a fresh tensordict so the policy's intermediate outputs never land in the batch
        act_in = TensorDict(
            {self.keys.observation: next_obs, self.keys.desired_goal: goal},
            batch_size=tensordict.batch_size,
            device=tensordict.device,
        )
        next_action = self.policy(act_in).get(self.keys.action)
        next_q = self.value_network(next_obs, goal, next_action, per_member=True, target=True)
        reward = next_td.get(k.reward)
        not_terminated = (~next_td.get(k.terminated, torch.zeros_like(reward, dtype=torch.bool))).to(reward.dtype)
        return (reward + self.gamma * not_terminated * next_q).clamp(*self.clip_range)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        if tensordict.batch_dims != 2 or tensordict.batch_size[0] != self.value_network.num_members:
            raise ValueError(
                f"expected a [K={self.value_network.num_members}, B] batch (one minibatch per member), "
                f"got batch_size {tuple(tensordict.batch_size)}"
            )
        k = self.tensor_keys
        target = self.value_target(tensordict)
        pred = self.value_network(
            tensordict.get(k.observation), tensordict.get(k.desired_goal), tensordict.get(k.action), per_member=True
        )
        per_member = (pred - target).pow(2).flatten(1).mean(1)  # [K]
        return TensorDict(
            {
                "loss_value": per_member.sum(),
                "loss_value_members": per_member.detach(),
                "pred_value": pred.detach().mean(),
                "target_value": target.mean(),
            },
            batch_size=[],
        )

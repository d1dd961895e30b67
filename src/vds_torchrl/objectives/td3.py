"""TD3 loss with the details of Baselines HER, as a subclass of torchrl's ``TD3Loss``."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives import TD3Loss

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.objectives.targets import HERTargetMixin


class HERTD3Loss(HERTargetMixin, TD3Loss):
    """torchrl ``TD3Loss`` (Fujimoto et al. 2018) plus Baselines HER's clipped target and action L2.

    Critic loss: ``sum_i mean (Q_i(s, a) - y)^2`` with
    ``y = clip(r + gamma * min_i Q'_i(s', clip(pi'(s') + eps, -max_u, max_u)), -1/(1-gamma), 0)``,
    ``eps = clip(N(0, policy_noise^2), -noise_clip, noise_clip)`` (torchrl's ``value_loss``).
    Actor loss: ``-mean Q_1(s, pi(s)) + action_l2 * mean((pi(s) / max_u)^2)``.

    Args:
        actor_network: deterministic actor (writes ``keys.action``).
        qvalue_networks: the twin critics, two independently initialised modules (stacked by torchrl).
        gamma: discount.
        max_action: ``max_u``; actions live in ``[-max_u, max_u]``.
        policy_noise, noise_clip: target smoothing noise std and clip, in action units
            (Fujimoto's ``0.2 * max_u`` and ``0.5 * max_u``).
        action_l2: weight of the action penalty (Baselines: 1.0).
        clip_return: clip the TD target to ``[-1/(1-gamma), 0]``.
        keys: tensordict key names.
    """

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_networks: list[TensorDictModule],
        *,
        gamma: float,
        max_action: float,
        policy_noise: float,
        noise_clip: float,
        action_l2: float = 1.0,
        clip_return: bool = True,
        keys: GoalKeys = DEFAULT_KEYS,
    ) -> None:
        super().__init__(
            actor_network,
            list(qvalue_networks),
            bounds=(-float(max_action), float(max_action)),
            num_qvalue_nets=len(qvalue_networks),
            policy_noise=policy_noise,
            noise_clip=noise_clip,
            loss_function="l2",  # Fujimoto's F.mse_loss (torchrl's default is smooth_l1)
            delay_actor=True,
            delay_qvalue=True,
        )
        self._set_her_target(keys, gamma, clip_return, action_l2)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """``-mean Q_1(s, pi(s)) + action_l2 * mean((pi(s)/max_u)^2)``; only the first critic is evaluated."""
        td = tensordict.select(*self.actor_network.in_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        action = td.get(self.tensor_keys.action)
        first_critic = self._cached_detach_qvalue_network_params[0]  # critics frozen in the actor loss
        with first_critic.to_module(self.qvalue_network, preserve_module_state=False):
            td = self.qvalue_network(td.select(*self.qvalue_network.in_keys, strict=False))
        q = td.get(self.tensor_keys.state_action_value).squeeze(-1)
        l2 = (action / self.max_action).pow(2).mean()
        loss = -q.mean() + self.action_l2 * l2
        return loss, {"state_action_value_actor": q.detach(), "action_l2": l2.detach()}

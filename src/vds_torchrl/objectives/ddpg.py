"""DDPG loss with the details of Baselines HER, as a subclass of torchrl's ``DDPGLoss``."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives import DDPGLoss

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.objectives.targets import HERTargetMixin


class HERDDPGLoss(HERTargetMixin, DDPGLoss):
    """torchrl ``DDPGLoss`` plus Baselines HER's action-L2 penalty and clipped TD target.

    Actor loss: ``-mean Q(s, pi(s)) + action_l2 * mean((pi(s) / max_u)^2)``.
    Critic loss: ``mean (Q(s, a) - clip(r + gamma * Q'(s', pi'(s')), -1/(1-gamma), 0))^2``.
    Both a target actor and a target critic are kept (``delay_actor=delay_value=True``).
    """

    def __init__(
        self,
        actor_network: TensorDictModule,
        value_network: TensorDictModule,
        *,
        gamma: float,
        max_action: float,
        action_l2: float = 1.0,
        clip_return: bool = True,
        keys: GoalKeys = DEFAULT_KEYS,
    ) -> None:
        super().__init__(actor_network, value_network, delay_actor=True, delay_value=True, loss_function="l2")
        self.max_action = max_action
        self._set_her_target(keys, gamma, clip_return, action_l2, with_action_key=False)

    def _bootstrap_network(self):
        return self.actor_critic  # V(s') = Q'(s', pi'(s'))

    def loss_actor(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        td_copy = tensordict.select(*self.actor_in_keys, *self.value_exclusive_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td_copy = self.actor_network(td_copy)
        action = td_copy.get(self.keys.action)
        with self._cached_detached_value_params.to_module(self.value_network, preserve_module_state=False):
            td_copy = self.value_network(td_copy)
        q = td_copy.get(self.tensor_keys.state_action_value).squeeze(-1)
        l2 = (action / self.max_action).pow(2).mean()
        loss = -q.mean() + self.action_l2 * l2
        return loss, {"action_l2": l2.detach()}

"""SAC loss with Baselines HER's clipped TD target, as a subclass of torchrl's ``SACLoss``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.objectives.targets import HERTargetMixin


class HERSACLoss(HERTargetMixin, SACLoss):
    """torchrl ``SACLoss`` (v2: twin Q, no V network, learned temperature) with a clipped TD target.

    Critic loss: ``sum_i mean (Q_i(s, a) - y)^2`` with
    ``y = clip(r + gamma * min_i [Q'_i(s', a') - alpha * log pi(a'|s')], -1/(1-gamma), 0)``,
    ``a' ~ pi(.|s')`` (torchrl's soft value, then Baselines' ``clip_return``).
    Actor loss: ``mean(alpha * log pi(a|s) - min_i Q_i(s, a)) + action_l2 * mean((a/max_u)^2)``,
    ``a`` reparameterised. Temperature: torchrl's ``-log_alpha * (log pi + target_entropy)``,
    ``target_entropy="auto"`` being ``-action_dim``; ``fixed_alpha`` keeps ``alpha_init``.

    Args:
        actor_network: the tanh-Normal actor (a ``ProbabilisticActor``).
        qvalue_networks: the twin critics, two independently initialised modules.
        gamma: discount.
        max_action: ``max_u`` (scale of the action penalty).
        action_spec: the bounded action spec (for ``target_entropy="auto"``).
        alpha_init, fixed_alpha, target_entropy: torchrl's temperature settings.
        action_l2: weight of the action penalty (0: torchrl's SAC actor loss).
        clip_return: clip the TD target to ``[-1/(1-gamma), 0]``.
        keys: tensordict key names.
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_networks: list[TensorDictModule],
        *,
        gamma: float,
        max_action: float,
        action_spec=None,
        alpha_init: float = 1.0,
        fixed_alpha: bool = False,
        target_entropy: float | str = "auto",
        action_l2: float = 0.0,
        clip_return: bool = True,
        keys: GoalKeys = DEFAULT_KEYS,
    ) -> None:
        super().__init__(
            actor_network,
            list(qvalue_networks),
            num_qvalue_nets=len(qvalue_networks),
            loss_function="l2",  # the SAC papers' MSE (torchrl's sota SAC config; the class default is smooth_l1)
            alpha_init=alpha_init,
            fixed_alpha=fixed_alpha,
            target_entropy=target_entropy,
            action_spec=action_spec,
            delay_actor=False,
            delay_qvalue=True,
        )
        self.max_u = float(max_action)
        self._set_her_target(keys, gamma, clip_return, action_l2)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """torchrl's SAC actor loss, plus ``action_l2 * mean((a/max_u)^2)`` of the reparameterised action."""
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            dist = self.actor_network.get_dist(tensordict)
            action, log_prob = compute_rsample_log_prob(dist)
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q.set(self.tensor_keys.action, action)
        td_q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
        min_q = td_q.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)
        l2 = (action / self.max_u).pow(2).mean()
        loss = (self._alpha * log_prob - min_q).mean() + self.action_l2 * l2
        return loss, {"log_prob": log_prob.detach(), "action_l2": l2.detach()}

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """torchrl's twin-critic loss (mean over the batch), also returning the predictions and the target."""
        target_value = self._compute_target_v2(tensordict)  # no grad; clipped by the value estimator
        td = self._vmap_qnetworkN0(
            tensordict.select(*self.qvalue_network.in_keys, strict=False), self.qvalue_network_params
        )
        pred = td.get(self.tensor_keys.state_action_value).squeeze(-1)  # [n_critics, B]
        loss = distance_loss(pred, target_value.expand_as(pred), loss_function=self.loss_function).sum(0).mean()
        td_error = (pred - target_value).abs().detach().max(0)[0]
        return loss, {"td_error": td_error, "pred_value": pred.detach(), "target_value": target_value.detach()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """torchrl's SAC v2 forward (reduction ``mean``) with ``pred_value``, ``target_value`` and ``action_l2``."""
        loss_qvalue, value_metadata = self.qvalue_v2_loss(tensordict)
        loss_actor, actor_metadata = self.actor_loss(tensordict)
        log_prob = actor_metadata["log_prob"]
        loss_alpha = self._alpha_loss(log_prob=log_prob).mean()
        tensordict.set(self.tensor_keys.priority, value_metadata["td_error"])
        out = TensorDict(
            loss_actor=loss_actor,
            loss_qvalue=loss_qvalue,
            loss_alpha=loss_alpha,
            alpha=self._alpha,
            entropy=-log_prob.mean(),
            pred_value=value_metadata["pred_value"],
            target_value=value_metadata["target_value"],
            action_l2=actor_metadata["action_l2"],
        )
        self._clear_weakrefs(
            tensordict, out, "actor_network_params", "qvalue_network_params", "target_qvalue_network_params"
        )
        return out

"""DDPG loss with the details of Baselines HER, as a subclass of torchrl's ``DDPGLoss``."""

from __future__ import annotations

import copy
import re
import warnings

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.objectives import DDPGLoss
from torchrl.objectives.value.functional import td0_return_estimate

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.objectives.targets import HERTargetMixin


class HERDDPGLoss(HERTargetMixin, DDPGLoss):
    """torchrl ``DDPGLoss`` plus Baselines HER's action-L2 penalty and clipped TD target.

    Actor loss: ``-mean Q(s, pi(s)) + action_l2 * mean((pi(s) / max_u)^2)``.
    Critic loss: ``mean (Q(s, a) - clip(r + gamma * Q'(s', pi'(s')), -1/(1-gamma), 0))^2``.
    Both a target actor and a target critic are kept (``delay_actor=delay_value=True``).

    :meth:`forward` computes torchrl's losses, bit for bit (tested), with the networks called on
    tensors: torchrl swaps each parameter set into its module per call (``to_module``) and goes
    through the value estimator's tensordict plumbing, ~1 ms of a 3x256 update
    (``benchmarks/ddpg_loss.py``). ``loss_value`` and ``loss_actor`` stay torchrl's path (with the
    HER changes below) for whoever calls them one by one. No ``td_error`` priority is written.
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
        # built here, not on the first forward: a compiled forward would trace their deepcopies, which
        # dynamo recompiles up to its limit
        self._build_views()

    def _apply(self, fn, *args, **kwargs):
        out = super()._apply(fn, *args, **kwargs)
        if getattr(self, "_network_views", None) is not None:  # not during __init__: built at its end
            self._build_views()  # moved or cast tensors: views of the new parameter sets
        return out

    def _build_views(self) -> None:
        """The networks of :meth:`forward`, each a copy of the inner module computing with one of the
        loss's parameter sets, shared and not copied (so they follow optimiser, target and load steps)."""
        with warnings.catch_warnings():  # built before the agent attaches its SoftUpdate: not a missing updater
            warnings.filterwarnings("ignore", message=re.escape(self.TARGET_NET_WARNING))
            targets = self.target_actor_network_params, self.target_value_network_params
        sets = {
            "actor": (self.actor_network, self.actor_network_params),
            "critic": (self.value_network, self.value_network_params),
            "critic_detached": (self.value_network, self.value_network_params.detach()),
            "target_actor": (self.actor_network, targets[0]),
            "target_critic": (self.value_network, targets[1]),
        }
        self._network_views = {name: _bound(net, params) for name, (net, params) in sets.items()}

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """``loss_value``, ``loss_actor`` and their metadata, as ``DDPGLoss.forward`` computes them."""
        actor, critic = self.actor_network, self.value_network
        if len(actor.in_keys) != 1 or critic.in_keys != [actor.in_keys[0], self.keys.action]:
            return super().forward(tensordict)  # networks of another shape: torchrl's own path
        nets = self._network_views
        (x_key,), (_, a_key) = actor.in_keys, critic.in_keys
        x, nxt = tensordict.get(x_key).detach(), tensordict.get("next")
        with torch.no_grad():  # TD target: Q'(s', pi'(s')), clipped
            x_next = nxt.get(x_key)
            q_next = nets["target_critic"](x_next, nets["target_actor"](x_next))
            target = (
                td0_return_estimate(
                    self.gamma_value,
                    q_next,
                    nxt.get(self.tensor_keys.reward),
                    terminated=nxt.get(self.tensor_keys.terminated, default=nxt.get(self.tensor_keys.done)),
                )
                .clamp(*self.clip_range)
                .squeeze(-1)
            )
        pred = nets["critic"](x, tensordict.get(a_key).detach()).squeeze(-1)
        loss_value = F.mse_loss(pred, target, reduction="none").mean()
        action = nets["actor"](x)
        q = nets["critic_detached"](x, action).squeeze(-1)
        l2 = (action / self.max_action).pow(2).mean()
        loss_actor = -q.mean() + self.action_l2 * l2
        pred = pred.detach()
        return TensorDict(
            loss_actor=loss_actor,
            loss_value=loss_value,
            pred_value=pred,
            target_value=target,
            td_error=(pred - target).pow(2),
            action_l2=l2.detach(),
            batch_size=[],
        )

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


def _bound(network: TensorDictModule, params: TensorDictBase) -> nn.Module:
    """A copy of ``network``'s inner module whose weights are the tensors of ``params`` themselves."""
    view = copy.deepcopy(network.module)
    for name, tensor in params.flatten_keys(".").items():
        owner, _, leaf = name.removeprefix("module.").rpartition(".")
        sub = view.get_submodule(owner)
        sub._parameters.pop(leaf, None)
        sub._buffers.pop(leaf, None)
        setattr(sub, leaf, tensor)  # a Parameter registers as one (the optimiser's); a plain tensor stays an attribute
    return view

"""What every goal-conditioned agent here shares: the normaliser, the value view, the checkpoint core."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import SoftUpdate

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.precision import FP32, Autocast

if TYPE_CHECKING:
    from torchrl.envs import EnvBase


def twin_critics(algo, dims, device, keys) -> list:
    """The two critics of the twin-critic agents (TD3, SAC), shaped by ``cfg.algo``, on ``device``."""
    from vds_torchrl.modules.twin import make_twin_critics

    sizes = dims.observation, dims.goal, dims.action, dims.max_action
    return [c.to(device) for c in make_twin_critics(*sizes, algo.hidden, algo.layers, keys)]


class GoalAgent:
    """Base of the agents (DDPG, TD3, SAC). Subclasses call ``__init__`` and set ``policy``
    (deterministic: normalises and acts), ``explore_policy`` and ``critic`` (writes
    ``state_action_value``; twin agents: the minimum of both), and build themselves in :meth:`from_parts`.

    Args:
        normalizer, actor: the agent's normaliser module and actor.
        loss: its torchrl loss (with ``keys``), which owns the actor's and the critics' parameters.
        critic_params: the loss's critic parameters (DDPG's ``value_network_params``, the twin
            agents' ``qvalue_network_params``).
        lr_actor, lr_critic: the two Adams' learning rates.
        polyak: the target networks' soft-update rate (``target_updater``).
        autocast: precision of the networks in ``update()`` (``trainer.precision``).
    """

    def __init__(
        self,
        normalizer,
        actor,
        loss,
        critic_params,
        lr_actor: float,
        lr_critic: float,
        polyak: float,
        autocast: Autocast,
    ) -> None:
        self.autocast = autocast
        self.normalizer, self.actor, self.loss = normalizer, actor, loss
        # fused Adam: one kernel for all parameters, ~8% off a 3x256 update on CPU
        self.actor_optim = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=lr_actor, fused=True)
        self.critic_optim = torch.optim.Adam(critic_params.values(True, True), lr=lr_critic, fused=True)
        self.target_updater = SoftUpdate(loss, eps=polyak)

    @classmethod
    def from_config(
        cls,
        algo,
        env: EnvBase,
        gamma: float,
        device: torch.device,
        keys: GoalKeys = DEFAULT_KEYS,
        autocast: Autocast = FP32,
        compile: bool = False,
    ):
        """Build from ``cfg.algo`` with the sizes of ``env``'s specs (``compile``: ``trainer.compile``).

        The sizes and the normaliser are built alike for every agent; :meth:`from_parts` builds the rest.
        """
        from vds_torchrl.envs.specs import GoalEnvDims
        from vds_torchrl.modules.networks import make_normalizer_module

        dims = GoalEnvDims.from_env(env, keys)
        n = algo.normalizer
        normalizer = make_normalizer_module(dims.observation, dims.goal, n.eps, n.clip, n.clip_obs, keys).to(device)
        return cls.from_parts(algo, dims, normalizer, gamma, device, keys, autocast, compile)

    @classmethod
    def from_parts(cls, algo, dims, normalizer, gamma, device, keys, autocast, compile):
        """The agent around ``normalizer``: its networks and loss from ``cfg.algo``, sized by ``dims``
        (a ``GoalEnvDims``); the other arguments are :meth:`from_config`'s."""
        raise NotImplementedError

    def _loss_forward(self, batch: TensorDictBase) -> TensorDictBase:
        with self.autocast():  # bf16 matrix products when trainer.precision asks; the losses come out fp32
            return self.loss(batch)

    def normalize_batch(self, batch: TensorDictBase) -> None:
        """Write the normalised inputs of a replay batch and of its next states (fp32, outside autocast)."""
        self.normalizer(batch)
        self.normalizer(batch.get("next"))

    @torch.no_grad()
    def value(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``Q(s, pi(s, g), g)`` of the online critic at the deterministic action, ``[*batch]``.

        The one view of the agent's value a curriculum gets (MEGA's cutoff, figures), so curricula
        work on any backbone that provides it.
        """
        k = self.loss.keys
        td = TensorDict({k.observation: observation, k.desired_goal: goal}, batch_size=observation.shape[:-1])
        with self.autocast():
            td = self.critic(self.policy(td))  # the policy normalises observation and goal, writes the action
        return td.get(k.state_action_value).squeeze(-1).float()

    def update_normalizer(self, observation: torch.Tensor, goal: torch.Tensor) -> None:
        """Add a batch of observations and goals to the running normaliser statistics."""
        self.normalizer.module.update(observation, goal)

    def common_state(self) -> dict:
        """Networks with their targets, normaliser and the two optimisers (the checkpoint-v1 layout)."""
        return {
            "loss": self.loss.state_dict(),
            "normalizer": self.normalizer.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
        }

    def load_common_state(self, state: dict) -> None:
        """In-place copies: the optimisers and the target updater keep pointing at the same tensors."""
        self.loss.load_state_dict(state["loss"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])

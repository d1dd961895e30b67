"""What every goal-conditioned agent here shares: the normaliser, the value view, the checkpoint core."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase


def twin_critic_parts(algo, env, device, keys):
    """``(dims, normaliser, twin critics)``: what the twin-critic agents (TD3, SAC) build alike from ``cfg.algo``."""
    from vds_torchrl.envs.specs import GoalEnvDims
    from vds_torchrl.modules.networks import make_normalizer_module
    from vds_torchrl.modules.twin import make_twin_critics

    dims = GoalEnvDims.from_env(env, keys)
    obs, goal, act, max_u = dims.observation, dims.goal, dims.action, dims.max_action
    n = algo.normalizer
    normalizer = make_normalizer_module(obs, goal, n.eps, n.clip, n.clip_obs, keys).to(device)
    critics = [c.to(device) for c in make_twin_critics(obs, goal, act, max_u, algo.hidden, algo.layers, keys)]
    return dims, normalizer, critics


class GoalAgent:
    """Base of the agents (DDPG, TD3, SAC). Subclasses set ``autocast``, ``normalizer``, ``policy``
    (deterministic: normalises and acts), ``critic`` (writes ``state_action_value``; twin agents: the
    minimum of both), ``loss`` (with ``keys``), ``actor_optim`` and ``critic_optim``."""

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

"""The TD3 agent (Fujimoto et al. 2018) with the normaliser, replay and schedule of Baselines HER."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential

from vds_torchrl.algorithms.base import GoalAgent, twin_critics
from vds_torchrl.modules.compile import CompiledOrEager, keep
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.modules.networks import make_actor, make_policy
from vds_torchrl.modules.precision import FP32, Autocast
from vds_torchrl.modules.twin import TwinQMin
from vds_torchrl.objectives.td3 import HERTD3Loss


class TD3Agent(GoalAgent):
    """TD3 on HER batches (SPEC section 8): every :meth:`update` is a twin-critic step, every
    ``policy_delay``-th one (the 1st, the ``1 + policy_delay``-th, ...) also an actor step.

    The target actor and critics are moved by ``target_updater`` (torchrl's ``SoftUpdate``,
    ``polyak``), which the loop steps once per cycle as for DDPG. ``policy`` normalises and acts
    deterministically; ``explore_policy`` adds Baselines' exploration. ``critic`` and
    :meth:`value` give the minimum of the twin online critics.
    """

    def __init__(
        self,
        normalizer,
        actor,
        exploration,
        loss: HERTD3Loss,
        lr_actor: float,
        lr_critic: float,
        polyak: float,
        policy_delay: int = 2,
        autocast: Autocast = FP32,
        compile: bool = False,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__(normalizer, actor, loss, loss.qvalue_network_params, lr_actor, lr_critic, polyak, autocast)
        self.critic = TwinQMin(loss, loss.keys)
        self.policy = make_policy(normalizer, actor)
        self.explore_policy = TensorDictSequential(self.policy, exploration)
        self.policy_delay = int(policy_delay)
        self.updates = 0  # update() calls so far (checkpointed: the actor's turn survives a resume)
        self._last_loss_actor = torch.zeros((), device=device)
        device = torch.device(device)
        self._critic_losses = CompiledOrEager(self._critic_forward, compile, device, "TD3 critic update")
        self._losses = CompiledOrEager(self._loss_forward, compile, device, "TD3 update")

    @classmethod
    def from_parts(cls, algo, dims, normalizer, gamma, device, keys, autocast, compile):
        """TD3's twin critics, actor, exploration and loss from ``cfg.algo`` (a ``TD3Config``)."""
        critics = twin_critics(algo, dims, device, keys)
        obs, goal, act, max_u = dims.observation, dims.goal, dims.action, dims.max_action
        actor = make_actor(obs, goal, act, max_u, algo.hidden, algo.layers, keys).to(device)
        exploration = EpsilonGaussianExploration(max_u, algo.exploration.noise_eps, algo.exploration.random_eps, keys)
        loss = HERTD3Loss(
            actor,
            critics,
            gamma=gamma,
            max_action=max_u,
            policy_noise=algo.policy_noise * max_u,  # Fujimoto's noise scales with the action bound
            noise_clip=algo.noise_clip * max_u,
            action_l2=algo.action_l2,
            clip_return=algo.clip_return,
            keys=keys,
        )
        return cls(
            normalizer,
            actor,
            exploration,
            loss,
            algo.lr_actor,
            algo.lr_critic,
            algo.polyak,
            algo.policy_delay,
            autocast,
            compile=compile,
            device=device,
        )

    def _critic_forward(self, batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        with self.autocast():
            loss_value, metadata = self.loss.value_loss(batch)
        return loss_value, metadata["pred_value"]

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One critic step on a replay batch, with an actor step on every ``policy_delay``-th call."""
        self.normalize_batch(batch)
        actor_turn = self.updates % self.policy_delay == 0
        self.updates += 1
        self.critic_optim.zero_grad(set_to_none=True)
        if actor_turn:
            losses = self._losses(batch)  # compiled when trainer.compile=true
            compiled = self._losses.is_compiled
            loss_value, pred_value = losses["loss_qvalue"], losses["pred_value"]
            self.actor_optim.zero_grad(set_to_none=True)
            # disjoint parameter sets: the critics are detached in the actor loss
            (loss_value + losses["loss_actor"]).backward()
            self.actor_optim.step()
            self._last_loss_actor = keep(losses["loss_actor"], compiled)
        else:
            loss_value, pred_value = self._critic_losses(batch)
            compiled = self._critic_losses.is_compiled
            loss_value.backward()
        self.critic_optim.step()
        return TensorDict(
            loss_critic=keep(loss_value, compiled),
            loss_actor=self._last_loss_actor,  # the last actor step's loss
            q_mean=keep(pred_value.mean(), compiled),  # both critics at the replayed actions
        )

    def state_dict(self) -> dict:
        """Networks, targets, normaliser, optimisers and the update count (DDPG's layout plus ``td3``)."""
        return {
            **self.common_state(),  # actor, twin critics and their target copies, normaliser, optimisers
            "td3": {"updates": torch.tensor(self.updates), "last_loss_actor": self._last_loss_actor.clone()},
        }

    def load_state_dict(self, state: dict) -> None:
        """In-place copies: the optimisers and the target updater keep pointing at the same tensors."""
        self.load_common_state(state)
        self.updates = int(state["td3"]["updates"])
        self._last_loss_actor = state["td3"]["last_loss_actor"].to(self._last_loss_actor.device)

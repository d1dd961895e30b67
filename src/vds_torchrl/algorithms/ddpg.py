"""The DDPG agent of Baselines HER: shared normaliser, actor, critic, target copies, two Adams."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential

from vds_torchrl.algorithms.base import GoalAgent
from vds_torchrl.modules.compile import CompiledOrEager, keep
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.modules.networks import make_actor, make_critic, make_policy
from vds_torchrl.modules.precision import FP32, Autocast
from vds_torchrl.objectives.ddpg import HERDDPGLoss


class DDPGAgent(GoalAgent):
    """DDPG on HER batches (SPEC section 3): one :meth:`update` is a critic and an actor step.

    ``policy`` normalises and acts deterministically (evaluation, VDS proposals);
    ``explore_policy`` adds Baselines' exploration (random actions + Gaussian noise).
    ``target_update_every`` 0: the loop steps ``target_updater`` once per cycle; N > 0:
    :meth:`update` steps it after every N-th update (mrl's schedule) and the loop does not.
    """

    def __init__(
        self,
        normalizer,
        actor,
        critic,
        exploration,
        loss: HERDDPGLoss,
        lr_actor: float,
        lr_critic: float,
        polyak: float,
        autocast: Autocast = FP32,
        compile: bool = False,
        device: torch.device | str = "cpu",
        target_update_every: int = 0,
    ) -> None:
        super().__init__(normalizer, actor, loss, loss.value_network_params, lr_actor, lr_critic, polyak, autocast)
        self.critic = critic
        self.policy = make_policy(normalizer, actor)
        self.explore_policy = TensorDictSequential(self.policy, exploration)
        self.target_update_every = int(target_update_every)
        self.updates = 0  # update() calls so far (checkpointed: the target schedule survives a resume)
        self._losses = CompiledOrEager(self._loss_forward, compile, torch.device(device), "DDPG update")

    @classmethod
    def from_parts(cls, algo, dims, normalizer, gamma, device, keys, autocast, compile):
        """DDPG's actor, critic, exploration and loss from ``cfg.algo`` (:meth:`GoalAgent.from_config`)."""
        obs, goal, act, max_u = dims.observation, dims.goal, dims.action, dims.max_action
        style = {"layer_norm": algo.layer_norm, "activation": algo.activation, "init": algo.init}
        actor = make_actor(obs, goal, act, max_u, algo.hidden, algo.layers, keys, **style).to(device)
        critic = make_critic(obs, goal, act, max_u, algo.hidden, algo.layers, keys, **style).to(device)
        exploration = EpsilonGaussianExploration(max_u, algo.exploration.noise_eps, algo.exploration.random_eps, keys)
        loss = HERDDPGLoss(
            actor,
            critic,
            gamma=gamma,
            max_action=max_u,
            action_l2=algo.action_l2,
            clip_return=algo.clip_return,
            keys=keys,
        )
        return cls(
            normalizer,
            actor,
            critic,
            exploration,
            loss,
            algo.lr_actor,
            algo.lr_critic,
            algo.polyak,
            autocast,
            compile=compile,
            device=device,
            target_update_every=algo.target_update_every,
        )

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One DDPG step on a replay batch (critic then actor, like Baselines); returns its losses."""
        self.normalize_batch(batch)
        losses = self._losses(batch)  # compiled when trainer.compile=true
        self.critic_optim.zero_grad(set_to_none=True)
        self.actor_optim.zero_grad(set_to_none=True)
        # the two losses touch disjoint parameter sets (critic params are detached in the actor loss)
        (losses["loss_value"] + losses["loss_actor"]).backward()
        self.critic_optim.step()
        self.actor_optim.step()
        self.updates += 1
        if self.target_update_every and self.updates % self.target_update_every == 0:
            self.target_updater.step()
        compiled = self._losses.is_compiled
        return TensorDict(
            loss_critic=keep(losses["loss_value"], compiled),
            loss_actor=keep(losses["loss_actor"], compiled),
            q_mean=keep(losses["pred_value"].mean(), compiled),
        )

    def state_dict(self) -> dict:
        """Networks, targets, normaliser, optimisers (the layout of earlier versions) and the update count."""
        return {**self.common_state(), "ddpg": {"updates": torch.tensor(self.updates)}}

    def load_state_dict(self, state: dict) -> None:
        """In-place copies: the optimisers and the target updater keep pointing at the same tensors."""
        self.load_common_state(state)
        self.updates = int(state.get("ddpg", {}).get("updates", 0))  # checkpoints before the key: 0

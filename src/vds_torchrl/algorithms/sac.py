"""The SAC agent (torchrl's ``SACLoss``) with the normaliser, replay and schedule of Baselines HER."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType

from vds_torchrl.algorithms.base import GoalAgent, twin_critics
from vds_torchrl.modules.compile import CompiledOrEager, keep
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.modules.precision import FP32, Autocast
from vds_torchrl.modules.tanh_normal import FixedExploration, make_tanh_normal_actor
from vds_torchrl.modules.twin import TwinQMin
from vds_torchrl.objectives.sac import HERSACLoss


class SACAgent(GoalAgent):
    """SAC on HER batches (SPEC section 8): one :meth:`update` is a twin-critic, an actor and a
    temperature step (one backward through their sum: the three touch disjoint parameters).

    ``policy`` normalises and takes the tanh-Normal's deterministic action ``max_u * tanh(loc)``
    (evaluation, VDS proposals, :meth:`value`); ``explore_policy`` samples from it, with
    Baselines' extra exploration only when ``algo.exploration`` asks (the presets: none).
    ``target_updater`` moves the target critics once per cycle (there is no target actor).
    """

    def __init__(
        self,
        normalizer,
        actor,
        loss: HERSACLoss,
        lr_actor: float,
        lr_critic: float,
        lr_alpha: float,
        polyak: float,
        exploration=None,
        autocast: Autocast = FP32,
        compile: bool = False,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__(normalizer, actor, loss, loss.qvalue_network_params, lr_actor, lr_critic, polyak, autocast)
        self.critic = TwinQMin(loss, loss.keys)
        self.policy = TensorDictSequential(normalizer, FixedExploration(actor, ExplorationType.DETERMINISTIC))
        sampling = [normalizer, FixedExploration(actor, ExplorationType.RANDOM)]
        self.explore_policy = TensorDictSequential(*sampling, *([exploration] if exploration is not None else []))
        # fixed_alpha: log_alpha is a buffer, nothing to optimise
        learned = isinstance(loss.log_alpha, torch.nn.Parameter)
        self.alpha_optim = torch.optim.Adam([loss.log_alpha], lr=lr_alpha) if learned else None
        self._losses = CompiledOrEager(self._loss_forward, compile, torch.device(device), "SAC update")

    @classmethod
    def from_parts(cls, algo, dims, normalizer, gamma, device, keys, autocast, compile):
        """SAC's twin critics, tanh-Normal actor, exploration and loss from ``cfg.algo`` (a ``SACConfig``)."""
        critics = twin_critics(algo, dims, device, keys)
        obs, goal, act, max_u = dims.observation, dims.goal, dims.action, dims.max_action
        actor = make_tanh_normal_actor(obs, goal, act, max_u, algo.hidden, algo.layers, keys).to(device)
        e = algo.exploration
        exploration = (
            EpsilonGaussianExploration(max_u, e.noise_eps, e.random_eps, keys) if e.noise_eps or e.random_eps else None
        )
        loss = HERSACLoss(
            actor,
            critics,
            gamma=gamma,
            max_action=max_u,
            action_spec=actor.spec,
            alpha_init=algo.alpha_init,
            fixed_alpha=algo.fixed_alpha,
            target_entropy="auto" if algo.target_entropy is None else float(algo.target_entropy),
            action_l2=algo.action_l2,
            clip_return=algo.clip_return,
            keys=keys,
        ).to(device)
        return cls(
            normalizer,
            actor,
            loss,
            algo.lr_actor,
            algo.lr_critic,
            algo.lr_alpha,
            algo.polyak,
            exploration,
            autocast,
            compile=compile,
            device=device,
        )

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One SAC step on a replay batch: critics, actor and temperature; returns its losses."""
        self.normalize_batch(batch)
        losses = self._losses(batch)  # compiled when trainer.compile=true
        optims = [o for o in (self.critic_optim, self.actor_optim, self.alpha_optim) if o is not None]
        for optim in optims:
            optim.zero_grad(set_to_none=True)
        (losses["loss_qvalue"] + losses["loss_actor"] + losses["loss_alpha"]).backward()
        for optim in optims:
            optim.step()
        compiled = self._losses.is_compiled
        return TensorDict(
            loss_critic=keep(losses["loss_qvalue"], compiled),
            loss_actor=keep(losses["loss_actor"], compiled),
            q_mean=keep(losses["pred_value"].mean(), compiled),  # both critics at the replayed actions
            loss_alpha=keep(losses["loss_alpha"], compiled),
            alpha=keep(losses["alpha"], compiled),
            entropy=keep(losses["entropy"], compiled),
        )

    def state_dict(self) -> dict:
        """Networks, target critics, temperature, normaliser and optimisers (DDPG's layout plus ``alpha_optim``)."""
        state = self.common_state()  # the loss holds actor, twin critics, their targets, log_alpha
        if self.alpha_optim is not None:
            state["alpha_optim"] = self.alpha_optim.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """In-place copies: the optimisers and the target updater keep pointing at the same tensors."""
        self.load_common_state(state)
        if self.alpha_optim is not None:
            self.alpha_optim.load_state_dict(state["alpha_optim"])

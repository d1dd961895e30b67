"""Value Disagreement Sampling (VDS): goals where a value ensemble disagrees most.

At every reset of a training env, :class:`~vds_torchrl.curriculum.vds_proposal.VDSGoalTransform`
draws ``N`` candidate goals from the env's own goal distribution, scores each with the
population std (ddof 0) of ``Q_e(s0, pi(s0, g), g)`` over the K ensemble members at the
episode's actual initial state ``s0``, and samples the training goal with probability
``f(std) / sum f(std)`` (paper Section 3, Algorithm 1).

:class:`VDSCurriculum` owns the ensemble, trains it once per cycle on the agent's stored
episodes with their original goals (no HER), and reports proposal statistics. The DDPG
agent never sees the ensemble: it only receives goals in the collected episodes.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.objectives import SoftUpdate

from vds_torchrl.curriculum.base import Curriculum
from vds_torchrl.curriculum.vds_proposal import (
    DISAGREEMENT_FUNCTIONS,
    VDSGoalTransform,
    goal_probabilities,
    value_disagreement,
)
from vds_torchrl.envs.specs import GoalEnvDims
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.compile import CompiledOrEager, keep
from vds_torchrl.modules.ensemble import EnsembleQFunction
from vds_torchrl.modules.precision import FP32, Autocast
from vds_torchrl.objectives.ensemble import EnsembleTDLoss

__all__ = [
    "DISAGREEMENT_FUNCTIONS",
    "VDSCurriculum",
    "VDSGoalTransform",
    "goal_probabilities",
    "make_vds_curriculum",
    "value_disagreement",
]


class VDSCurriculum(Curriculum):
    """VDS goal curriculum: a value ensemble trained beside the agent, proposing goals at reset.

    Per cycle (:meth:`train_cycle`): the members' normalisers take the episodes stored since
    the last cycle (original goals, each member its own sample of them); ``n_batches``
    updates in which each member gets its own ``batch_size`` original-goal transitions from
    the whole buffer; one polyak target update (torchrl ``SoftUpdate``).
    """

    name = "vds"

    def __init__(
        self,
        ensemble: EnsembleQFunction,
        policy: TensorDictModuleBase,
        *,
        gamma: float,
        n_candidates: int = 1000,
        disagreement: str = "identity",
        batch_size: int = 1000,
        n_batches: int = 100,
        lr: float = 1e-3,
        polyak: float = 0.95,
        clip_return: bool = True,
        keys: GoalKeys = DEFAULT_KEYS,
        device: str | torch.device = "cpu",
        history: int = 50,
        autocast: Autocast = FP32,
        compile: bool = False,
    ) -> None:
        self.ensemble, self.keys, self.device, self.autocast = ensemble, keys, torch.device(device), autocast
        self.batch_size, self.n_batches = int(batch_size), int(n_batches)
        self.loss = EnsembleTDLoss(ensemble, policy, gamma=gamma, clip_return=clip_return, keys=keys)
        # fused: one kernel over the stacked members (~0.3 ms a step here against 0.7-1.5 ms unfused)
        self.optimizer = torch.optim.Adam(ensemble.params.values(True, True), lr=lr, fused=True)
        self.target_updater = SoftUpdate(self.loss, eps=polyak)
        self._losses = CompiledOrEager(self._loss_forward, compile, self.device, "VDS ensemble update")
        self.transform = VDSGoalTransform(
            ensemble, policy, n_candidates, disagreement, keys=keys, history=history, autocast=autocast
        )
        self._episodes_seen = 0  # replay.write_count at the last normaliser update

    def wrap_env(self, env: EnvBase) -> EnvBase:
        return TransformedEnv(env, self.transform)

    def _new_rows(self, replay) -> torch.Tensor:
        """Rows of the episodes written since the last call (the ring writer's order)."""
        written = replay.write_count
        capacity = replay._storage.max_size
        n_new = min(written - self._episodes_seen, capacity, len(replay))
        self._episodes_seen = written
        return (written - n_new + torch.arange(n_new, device=self.device)) % capacity

    def _sample(self, replay, rows: torch.Tensor, per_member: int) -> TensorDictBase:
        """``[K, per_member]`` original-goal transitions, drawn independently for each member."""
        k = self.ensemble.num_members
        return replay.sample_from(rows, k * per_member, relabel_probability=0.0).reshape(k, per_member)

    def _loss_forward(self, batch):
        with self.autocast():  # the networks' precision; the TD errors and loss come out fp32
            return self.loss(batch)

    def train_cycle(self, replay) -> dict[str, float]:
        if len(replay) == 0:
            return {}
        new_rows = self._new_rows(replay)
        if new_rows.numel():
            fresh = self._sample(replay, new_rows, new_rows.numel() * replay.episode_length)
            self.ensemble.normalizer.update(fresh.get(self.keys.observation), fresh.get(self.keys.desired_goal))
        if self.n_batches == 0:
            return {}
        rows = torch.arange(len(replay), device=self.device)
        losses, q = [], []
        for _ in range(self.n_batches):
            batch = self._sample(replay, rows, self.batch_size)
            out = self._losses(batch)  # compiled when trainer.compile=true
            self.optimizer.zero_grad(set_to_none=True)
            out["loss_value"].backward()
            self.optimizer.step()
            losses.append(keep(out["loss_value_members"].mean(), self._losses.is_compiled))
            q.append(keep(out["pred_value"], self._losses.is_compiled))
        self.target_updater.step()
        return {"ensemble_loss": torch.stack(losses).mean().item(), "ensemble_q_mean": torch.stack(q).mean().item()}

    def epoch_metrics(self) -> dict[str, float]:
        return self.transform.pop_metrics()

    @property
    def recent_goals(self) -> torch.Tensor | None:
        """The last (up to 50) chosen training goals, oldest first."""
        return self.transform.recent_goals

    def state_dict(self) -> dict:
        return {
            "ensemble": self.ensemble.state_dict(),  # online + target params, normalisers
            "optimizer": self.optimizer.state_dict(),
            "episodes_seen": self._episodes_seen,
            "proposals": self.transform.pending_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        # in-place copies: the SoftUpdate and the optimiser keep pointing at the same tensors
        self.ensemble.load_state_dict(state["ensemble"])
        self.optimizer.load_state_dict(state["optimizer"])
        self._episodes_seen = int(state.get("episodes_seen", 0))
        self.transform.load_pending_state(state.get("proposals", {}))


def make_vds_curriculum(
    cfg,
    env: EnvBase,
    agent,
    replay,
    gamma: float,
    device,
    keys: GoalKeys = DEFAULT_KEYS,
    autocast: Autocast = FP32,
) -> VDSCurriculum:
    """Build :class:`VDSCurriculum` from ``cfg.curriculum`` (and ``cfg.algo`` for the shared settings).

    Members copy the critic's shape (``algo.hidden``, ``algo.layers``), the agent's normaliser
    settings, ``algo.polyak`` and ``algo.clip_return``. The settings were checked at start
    (:func:`vds_torchrl.validation.validate_config`).
    """
    c, a = cfg.curriculum, cfg.algo
    n, dims = a.normalizer, GoalEnvDims.from_env(env, keys)
    ensemble = EnsembleQFunction(
        dims.observation,
        dims.goal,
        dims.action,
        dims.max_action,
        num_members=c.ensemble_size,
        hidden=a.hidden,
        layers=a.layers,
        eps=n.eps,
        clip=n.clip,
        clip_obs=n.clip_obs,
    ).to(device)
    return VDSCurriculum(
        ensemble,
        agent.policy,
        gamma=gamma,
        n_candidates=c.n_candidates,
        disagreement=str(c.disagreement),  # the Disagreement member's value
        batch_size=c.ensemble_batch_size,
        n_batches=c.ensemble_n_batches,
        lr=c.ensemble_lr,
        polyak=a.polyak,
        clip_return=a.clip_return,
        keys=keys,
        device=device,
        autocast=autocast,
        compile=cfg.trainer.compile,
    )

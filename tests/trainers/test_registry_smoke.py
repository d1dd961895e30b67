"""Every registered env x curriculum x algorithm composes, validates and trains one tiny epoch.

Parametrised over the registries, so a new entry is covered the moment it is registered.
"""

from __future__ import annotations

import math

import pytest

from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.envs.registry import ENVS
from vds_torchrl.trainers import Trainer

# each algorithm's preset with relabelling on (the algo= yaml that selects it)
ALGO_PRESET = {"ddpg": "ddpg_her"}
CASES = [(env, curriculum, algo) for env in ENVS for curriculum in CURRICULA for algo in ALGORITHMS]
SHRINK = ["env.max_episode_steps=5", "curriculum.n_candidates=8", "trainer.checkpoint_every=0"]


def test_every_algorithm_has_a_preset():
    assert set(ALGO_PRESET) == set(ALGORITHMS.names())


@pytest.mark.parametrize(("env", "curriculum", "algo"), CASES, ids=["-".join(c) for c in CASES])
def test_smoke_run(compose, tiny, tmp_path, env, curriculum, algo):
    cfg = compose([*tiny, f"env={env}", f"curriculum={curriculum}", f"algo={ALGO_PRESET[algo]}", *SHRINK])
    assert (cfg.env.id, cfg.curriculum.method, cfg.algo.name) == (ENVS[env].id, curriculum, algo)
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    try:
        history = trainer.train()
    finally:
        trainer.close()
    (metrics,) = history
    assert metrics["env_steps"] == cfg.trainer.n_cycles * cfg.env.num_envs * 5
    assert all(math.isfinite(metrics[k]) for k in ("train/loss_critic", "train/loss_actor", "train/q_mean"))
    assert trainer.replay.n_transitions == cfg.trainer.n_cycles * cfg.env.num_envs * 5

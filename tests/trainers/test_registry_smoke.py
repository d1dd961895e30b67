"""Registered envs, curricula and algorithms compose, validate and train one tiny epoch together.

Parametrised over the registries, so a new entry is covered the moment it is registered: every
env with the uniform and VDS curricula, and every curriculum on one env of each family (maze,
Fetch, Hand reaching, Hand manipulation) and on both Ant mazes, with DDPG; every other algorithm on one env of each
family with uniform and VDS, and with every curriculum on maze_a.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.config import config_dir
from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.envs.registry import ENVS
from vds_torchrl.trainers import Trainer

ALGO_YAMLS = {p.stem for p in (Path(config_dir()) / "algo").glob("*.yaml")}
# each algorithm's preset with relabelling on (``algo=<name>_her``), else the yaml of its own name,
# so a newly registered algorithm is smoke-run without editing this file
ALGO_PRESET = {a: f"{a}_her" if f"{a}_her" in ALGO_YAMLS else a for a in ALGORITHMS.names()}
FAMILY_ENVS = ("maze_a", "fetch_push", "hand_reach", "hand_manipulate_block_rotate_z")
PAIRS = [(env, c) for env in ENVS for c in ("uniform", "vds")]
PAIRS += [(env, c) for c in CURRICULA for env in FAMILY_ENVS if (env, c) not in PAIRS]
PAIRS += [(env, c) for c in CURRICULA for env in ("ant_umaze", "ant_open") if (env, c) not in PAIRS]
# DDPG on the whole matrix; the other backbones (same envs, replay and curricula code) on one
# env of each family with uniform and VDS, and every curriculum on maze_a, to keep the suite fast
OTHER_PAIRS = [(env, c) for env in FAMILY_ENVS for c in ("uniform", "vds")]
OTHER_PAIRS += [("maze_a", c) for c in CURRICULA if ("maze_a", c) not in OTHER_PAIRS]
CASES = [
    (env, curriculum, algo) for algo in ALGORITHMS for env, curriculum in (PAIRS if algo == "ddpg" else OTHER_PAIRS)
]
SHRINK = ["env.max_episode_steps=5", "curriculum.n_candidates=8", "trainer.checkpoint_every=0"]


def test_every_algorithm_has_a_preset():
    assert set(ALGO_PRESET.values()) <= ALGO_YAMLS, "add conf/algo/<name>.yaml for every registered algorithm"


@pytest.mark.parametrize(("env", "curriculum", "algo"), CASES, ids=["-".join(c) for c in CASES])
def test_smoke_run(compose, tiny, tmp_path, env, curriculum, algo):
    cfg = compose([*tiny, f"env={env}", f"curriculum={curriculum}", f"algo={ALGO_PRESET[algo]}", *SHRINK])
    assert (cfg.env.id, cfg.curriculum.method, cfg.algo.name) == (ENVS[env].id, curriculum, algo)
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    k, T, n_episodes = trainer.keys, 5, cfg.trainer.n_cycles * cfg.env.num_envs
    rollouts = []  # each cycle's [num_envs, T] training rollout, as the loop got it
    collect = trainer.collect

    def recording_collect():
        rollout = collect()
        rollouts.append(rollout.clone())
        return rollout

    trainer.collect = recording_collect
    try:
        history = trainer.train()
    finally:
        trainer.close()
    (metrics,) = history
    assert trainer.T == T and metrics["env_steps"] == trainer.env_steps == n_episodes * T
    assert all(math.isfinite(metrics[key]) for key in ("train/loss_critic", "train/loss_actor", "train/q_mean"))
    assert len(rollouts) == cfg.trainer.n_cycles and all(r.batch_size == (cfg.env.num_envs, T) for r in rollouts)
    assert len(trainer.replay) == n_episodes and trainer.replay.n_transitions == n_episodes * T

    # the env's own reward is the family's reward of (ag_{t+1}, g), the function HER relabels with
    family = trainer.base_env.family
    steps = torch.cat(rollouts)  # [n_episodes, T]: the replay rows, in the order they were written
    env_reward = steps.get(("next", k.reward)).squeeze(-1)
    torch.testing.assert_close(
        env_reward,
        family.reward(steps.get(("next", k.achieved_goal)), steps.get(k.desired_goal)),
        rtol=0,
        atol=0,
        check_dtype=False,
    )
    # the replay holds exactly those episodes: frame t + 1 of a row is the step's ag_{t+1}
    stored = trainer.replay._storage._storage[:n_episodes]
    achieved = torch.cat([steps.get(k.achieved_goal), steps.get(("next", k.achieved_goal))[:, -1:]], dim=1)
    assert torch.equal(stored.get(k.achieved_goal), achieved)
    assert torch.equal(stored.get(k.desired_goal)[:, :T], steps.get(k.desired_goal))
    # replay transitions (t, t + 1, t') without relabelling carry the env's reward of that very step ...
    episode, frame = trainer.replay._sampler.draw(torch.arange(n_episodes), 64)
    frames = trainer.replay._storage.get((episode, frame))
    her = trainer.replay.relabel.relabel(frames, 0.0)
    torch.testing.assert_close(
        her.get(("next", k.reward)).squeeze(-1),
        env_reward[episode[:, 0], frame[:, 0]],
        rtol=0,
        atol=0,
        check_dtype=False,
    )
    # ... and relabelled, the future ag_{t'} as goal and the family's reward of the stored ag_{t+1} for it
    her = trainer.replay.relabel.relabel(frames, 1.0)
    next_achieved = achieved[episode[:, 1], frame[:, 1]]
    assert torch.equal(her.get(k.desired_goal), achieved[episode[:, 2], frame[:, 2]])
    assert torch.equal(her.get(("next", k.achieved_goal)), next_achieved)
    torch.testing.assert_close(
        her.get(("next", k.reward)).squeeze(-1),
        family.reward(next_achieved, her.get(k.desired_goal)),
        rtol=0,
        atol=0,
        check_dtype=False,
    )

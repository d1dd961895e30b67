"""Fixtures of the curriculum tests: tiny agents' policies, ensembles and filled replay buffers."""

from __future__ import annotations

import pytest

from vds_torchrl.keys import DEFAULT_KEYS
from vds_torchrl.modules.ensemble import EnsembleQFunction
from vds_torchrl.modules.networks import make_actor, make_normalizer_module, make_policy
from vds_torchrl.replay.her import EpisodeReplayBuffer, rollout_to_episodes


def _policy(env, hidden: int = 16):
    norm = make_normalizer_module(env.observation_dim, env.goal_dim, 0.01, 5.0, 200.0)
    actor = make_actor(env.observation_dim, env.goal_dim, env.action_dim, env.max_action, hidden, 2)
    return make_policy(norm, actor)


def _ensemble(env, k: int = 3, hidden: int = 16) -> EnsembleQFunction:
    return EnsembleQFunction(env.observation_dim, env.goal_dim, env.action_dim, env.max_action, k, hidden, 2)


@pytest.fixture
def tiny_policy():
    """``env -> policy`` (normaliser + actor, 2 x 16) with the env's dimensions."""
    return _policy


@pytest.fixture
def tiny_ensemble():
    """``(env, k) -> EnsembleQFunction`` (2 x 16) with the env's dimensions."""
    return _ensemble


@pytest.fixture
def filled_replay():
    """``(env, n_rollouts) -> EpisodeReplayBuffer`` holding ``n_rollouts * num_envs`` random episodes."""

    def fill(env, n_rollouts: int, capacity_episodes: int = 1000) -> EpisodeReplayBuffer:
        T = env.max_episode_steps
        replay = EpisodeReplayBuffer(capacity_episodes * T, T, env.family, 0.8, keys=DEFAULT_KEYS)
        for _ in range(n_rollouts):
            replay.extend(rollout_to_episodes(env.rollout(T, break_when_any_done=False)))
        return replay

    return fill

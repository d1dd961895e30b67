"""HER "future" relabelling: fraction, future index, rewards, wrap-around, episode integrity, memory."""

from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from vds_torchrl.envs.factory import make_env
from vds_torchrl.envs.families import DistanceThresholdFamily
from vds_torchrl.replay.her import RELABELLED_KEY, EpisodeReplayBuffer, rollout_to_episodes

T = 50


def coded_episodes(n: int, first_id: int, obs_dim: int = 5) -> TensorDict:
    """Episodes whose achieved goal encodes (episode id, frame) so every sample can be traced."""
    ep = torch.arange(first_id, first_id + n, dtype=torch.float32).view(n, 1).expand(n, T + 1)
    frame = torch.arange(T + 1, dtype=torch.float32).view(1, T + 1).expand(n, T + 1)
    ag = torch.stack([ep, frame, torch.zeros_like(ep)], dim=-1)
    return TensorDict(
        {
            "observation": torch.cat([ag, torch.zeros(n, T + 1, obs_dim - 3)], -1),
            "achieved_goal": ag,
            "desired_goal": torch.stack([ep, torch.full_like(ep, -1.0), torch.ones_like(ep)], -1),
            "action": torch.randn(n, T + 1, 4),
            "is_success": torch.zeros(n, T + 1, 1, dtype=torch.bool),
        },
        batch_size=[n, T + 1],
    )


@pytest.fixture
def family():
    return DistanceThresholdFamily(3, 0.05)


def test_relabel_fraction_and_future_index(family):
    rb = EpisodeReplayBuffer(100 * T, T, family, relabel_probability=0.8)
    rb.extend(coded_episodes(40, 0))
    batch, info = rb.sample(20_000, return_info=True)
    relabelled = batch[RELABELLED_KEY]
    assert abs(relabelled.float().mean().item() - 0.8) < 0.015
    episode, frames = info["index"]
    t, t_next, t_future = frames.unbind(-1)
    assert torch.equal(t_next, t + 1)
    assert (t_future > t).all() and (t_future <= T).all()
    # t' is uniform over (t, T]: both ends are reached, including the final frame T
    assert (t_future == t + 1).any() and (t_future == T).any()
    # a relabelled goal is the achieved goal of the *same* episode at t'
    g = batch["desired_goal"][relabelled]
    assert torch.equal(g[:, 0], episode[relabelled][:, 0].float())
    assert torch.equal(g[:, 1], t_future[relabelled].float())
    # the others keep the stored goal, and the next observation is frame t + 1
    assert (batch["desired_goal"][~relabelled][:, 1] == -1).all()
    assert torch.equal(batch["next", "achieved_goal"][:, 1], (t + 1).float())
    assert torch.equal(batch["observation"][:, 1], t.float())


def test_relabel_probability_zero_and_validation(family):
    rb = EpisodeReplayBuffer(10 * T, T, family, relabel_probability=0.0)
    rb.extend(coded_episodes(3, 0))
    assert not rb.sample(1000)[RELABELLED_KEY].any()
    with pytest.raises(ValueError, match=r"relabel_probability must be in \[0, 1\]"):
        EpisodeReplayBuffer(10 * T, T, family, relabel_probability=1.5)


def test_correct_after_wraparound(family):
    capacity_episodes = 8
    rb = EpisodeReplayBuffer(capacity_episodes * T, T, family, relabel_probability=0.8)
    for start in range(0, 30, 2):  # 30 episodes through an 8-episode ring
        rb.extend(coded_episodes(2, start))
    assert len(rb) == capacity_episodes
    batch, info = rb.sample(5000, return_info=True)
    ids = batch["achieved_goal"][:, 0]
    # only the newest 8 episodes remain and are sampled
    assert set(ids.long().tolist()) == set(range(22, 30))
    # every transition stays inside one episode: current, next and future frames agree on the id
    assert torch.equal(batch["next", "achieved_goal"][:, 0], ids)
    relabelled = batch[RELABELLED_KEY]
    assert torch.equal(batch["desired_goal"][:, 0], ids)  # stored goals also carry the id
    assert (batch["desired_goal"][relabelled][:, 1] > batch["achieved_goal"][relabelled][:, 1]).all()


def test_relabelled_reward_equals_env_compute_reward():
    gym.register_envs(gymnasium_robotics)
    env = make_env("FetchPush-v4", num_envs=2, seed=1)
    torch.manual_seed(0)
    rollout = env.rollout(T, break_when_any_done=False)
    rb = EpisodeReplayBuffer(100 * T, T, env.family, relabel_probability=0.8)
    rb.extend(rollout_to_episodes(rollout))
    batch = rb.sample(4000)
    # FetchPush's object rarely moves under random actions: many relabelled goals are reached
    ag, g = batch["next", "achieved_goal"].double().numpy(), batch["desired_goal"].double().numpy()
    expected = env.simulators[0].compute_reward(ag, g, None)
    np.testing.assert_array_equal(batch["next", "reward"].squeeze(-1).numpy(), expected.astype(np.float32))
    assert (expected == 0).any() and (expected == -1).any()
    env.close()


def test_parallel_env_episodes_never_mixed():
    env = make_env("FetchReach-v4", num_envs=2, seed=2)
    torch.manual_seed(0)
    rollout = env.rollout(T, break_when_any_done=False)
    episodes = rollout_to_episodes(rollout)
    assert episodes.batch_size == (2, T + 1)
    for i in range(2):
        # frame t+1 of row i is env i's next observation at step t, and its goal is env i's goal
        assert torch.equal(episodes["observation"][i, 1:], rollout["next", "observation"][i])
        assert torch.equal(episodes["observation"][i, :-1], rollout["observation"][i])
        assert torch.equal(episodes["desired_goal"][i, :-1], rollout["desired_goal"][i])
    assert not torch.equal(episodes["desired_goal"][0, 0], episodes["desired_goal"][1, 0])
    env.close()


def test_memory_is_one_copy_of_the_data(family):
    n_episodes, obs_dim = 200, 25
    rb = EpisodeReplayBuffer(n_episodes * T, T, family)
    rb.extend(coded_episodes(n_episodes, 0, obs_dim=obs_dim))
    stored = sum(v.numel() * v.element_size() for v in rb._storage._storage.values(True, True))
    one_copy = n_episodes * T * 4 * (obs_dim + 3 + 3 + 4)  # float32 (o, ag, g, u) per step
    assert stored <= 1.2 * one_copy, stored / one_copy


@pytest.mark.parametrize("memmap", [False, True])
def test_frame_gather_equals_the_plain_storage_get(family, tmp_path, memmap):
    from torchrl.data import LazyMemmapStorage, LazyTensorStorage

    from vds_torchrl.replay.her import EpisodeMemmapStorage, EpisodeStorage

    n = 12
    if memmap:
        ours, plain = (
            EpisodeMemmapStorage(n, scratch_dir=str(tmp_path / "a")),
            LazyMemmapStorage(n, scratch_dir=str(tmp_path / "b")),
        )
    else:
        ours, plain = EpisodeStorage(n), LazyTensorStorage(n)
    rb = EpisodeReplayBuffer(n * T, T, family, storage=ours)
    for first in (0, 8, 16):  # the third extend wraps the ring
        episodes = coded_episodes(8, first)
        rows = rb.extend(episodes)
        plain.set(rows, episodes)
    index = rb._sampler.sample(ours, 4096)[0]
    fast, reference = ours.get(index), plain.get(index)
    assert set(fast.keys()) == set(ours.frames_read)
    for key, m in ours.frames_read.items():
        assert torch.equal(fast[key], reference[key][:, :m]), key
    assert torch.equal(ours.get(torch.arange(n))["observation"], plain.get(torch.arange(n))["observation"])

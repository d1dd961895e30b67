"""HER "future" relabelling: fraction, future index, rewards, wrap-around, episode integrity, memory.

The statistical tests use a fixed seed; each states its false-alarm rate (for an arbitrary
seed) and its power against the mutants of ``tests/mutants.py``, which shows them failing.
"""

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
    assert (t_future > t).all() and (t_future <= T).all()  # the law of t' - t: test_future_offset_is_uniform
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


def chi2_sf(statistic: float, df: int) -> float:
    """Upper tail P(chi2_df >= statistic) (= scipy.stats.chi2.sf, which the venv lacks)."""
    a, x = torch.tensor(df / 2, dtype=torch.float64), torch.tensor(statistic / 2, dtype=torch.float64)
    return torch.special.gammaincc(a, x).item()


def chi2_uniform(counts: torch.Tensor) -> tuple[float, int]:
    """Pearson statistic and degrees of freedom of ``counts`` against the uniform law on its cells."""
    counts = counts.double()
    expected = counts.sum() / counts.numel()
    return ((counts - expected) ** 2 / expected).sum().item(), counts.numel() - 1


# Per chi-square test: reject when p < ALPHA. The six tests below together false-alarm with
# probability <= 6e-5 for an arbitrary seed (union bound); the critical values are
# chi2_{49} = 103.1, chi2_{24} = 65.6, chi2_{4} = 28.5, chi2_{1225} = 1447.7 (at 1 - 1e-5).
ALPHA = 1e-5


def test_future_offset_is_uniform(family):
    """t ~ U{0..T-1}, episode ~ U(stored), and t' - t ~ U{1..T-t} for every t: Pearson chi-square.

    t, t' and the episode are read from the sampled *data* (coded episodes, every goal relabelled:
    observation[1] = t, desired_goal = ag_{t'} = (episode, t', 0)), not from the sampler's index.
    Power against the mutant ``offset = rand**3 * (T - t)`` (t' piled up next to t + 1), with
    n_t = N / T = 5000 draws per t: noncentrality lambda = n_t sum_d (p_mut(d) - 1/m)^2 m with
    m = T - t and p_mut(d) = (d/m)^(1/3) - ((d-1)/m)^(1/3): lambda = 17865 at t = 0 (critical
    value 103), 12804 at t = 25 (66), 4720 at t = 45 (28.5), 597054 pooled over all t (1448), so
    each of the four tests rejects it with probability 1 - 1e-100 or more. The pooled test still
    has power ~1 against the far milder ``rand**1.1`` (lambda = 2197, expected statistic 3422).
    """
    n_episodes, N = 40, 250_000
    rb = EpisodeReplayBuffer(n_episodes * T, T, family, relabel_probability=1.0)
    rb.extend(coded_episodes(n_episodes, 0))
    torch.manual_seed(20240611)
    batch = rb.sample(N)
    assert batch[RELABELLED_KEY].all()
    episode = batch["achieved_goal"][:, 0].long()
    t = batch["observation"][:, 1].long()
    t_future = batch["desired_goal"][:, 1].long()
    assert torch.equal(batch["desired_goal"][:, 0].long(), episode)  # t' is a frame of the same episode
    d = t_future - t
    assert (d >= 1).all() and (t_future <= T).all()

    stat, df = chi2_uniform(torch.bincount(t, minlength=T))
    assert df == T - 1 and chi2_sf(stat, df) > ALPHA, f"t is not uniform on 0..T-1: chi2 = {stat:.1f}, df = {df}"
    stat, df = chi2_uniform(torch.bincount(episode, minlength=n_episodes))
    assert chi2_sf(stat, df) > ALPHA, f"episodes are not drawn uniformly: chi2 = {stat:.1f}, df = {df}"

    # counts[t, d - 1]: under the law, row t is uniform on its first T - t cells (d = 1..T - t)
    counts = torch.zeros(T, T, dtype=torch.long)
    counts.index_put_((t, d - 1), torch.ones_like(t), accumulate=True)
    pooled, pooled_df = 0.0, 0
    for t0 in range(T):
        stat, df = chi2_uniform(counts[t0, : T - t0])
        pooled, pooled_df = pooled + stat, pooled_df + df
        if t0 in (0, 25, 45):  # t' - t for a fixed t
            p = chi2_sf(stat, df)
            assert p > ALPHA, f"t' - t given t = {t0} is not uniform on 1..{T - t0}: chi2 = {stat:.1f}, df = {df}"
    assert pooled_df == (T - 1) * T // 2
    p = chi2_sf(pooled, pooled_df)
    assert p > ALPHA, f"t' - t given t is not uniform on 1..T-t (all t): chi2 = {pooled:.1f}, df = {pooled_df}"


def test_relabelled_reward_is_rebuilt_from_the_sampled_index(family):
    """Reward = -(|ag_{t+1} - g| > 0.05) for the goal g the sample carries, rebuilt from (episode, t, t').

    The coded achieved goals move by 1 every frame (threshold 0.05), and the stored goal is
    ag_30 of its episode, so a transition earns 0 exactly when g = ag_{t+1}: after relabelling
    when t' = t + 1 (share 0.8 * H_50 / 50 = 7.2%), otherwise when t + 1 = 30. A reward from
    ag_t instead of ag_{t+1} gets every one of those (~1500 of 20000) wrong.
    """
    episodes = coded_episodes(40, 0)
    episodes["desired_goal"] = episodes["achieved_goal"][:, 30:31].expand(-1, T + 1, -1).clone()
    rb = EpisodeReplayBuffer(40 * T, T, family, relabel_probability=0.8)
    rb.extend(episodes)
    torch.manual_seed(7)
    batch, info = rb.sample(20_000, return_info=True)
    episode, frames = info["index"]
    e, (t, t_next, t_future) = episode[:, 0], frames.unbind(-1)
    assert torch.equal(episode, e.unsqueeze(-1).expand(-1, 3)) and torch.equal(t_next, t + 1)
    ag, stored_goal = episodes["achieved_goal"], episodes["desired_goal"]
    relabelled = batch[RELABELLED_KEY]
    goal = torch.where(relabelled.unsqueeze(-1), ag[e, t_future], stored_goal[e, t])
    assert torch.equal(batch["desired_goal"], goal) and torch.equal(batch["next", "desired_goal"], goal)
    assert torch.equal(batch["achieved_goal"], ag[e, t])
    assert torch.equal(batch["next", "achieved_goal"], ag[e, t + 1])

    def sparse_reward(achieved):  # the Fetch/maze reward, written out
        return -(torch.linalg.vector_norm(achieved.double() - goal.double(), dim=-1) > 0.05).float()

    expected = sparse_reward(ag[e, t + 1])
    wrong = batch["next", "reward"].squeeze(-1) != expected
    assert not wrong.any(), f"{wrong.sum()} of {len(wrong)} rewards differ from -(|ag_(t+1) - g| > 0.05)"
    # the data tell ag_{t+1} from ag_t: both branches earn 0 sometimes, and ag_t would be wrong often
    assert (expected[relabelled] == 0).sum() > 1000 and (expected[~relabelled] == 0).sum() > 50
    assert (sparse_reward(ag[e, t]) != expected).sum() > 1000


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "FetchPush-v4"])
def test_relabelled_reward_equals_env_compute_reward(env_id):
    """Rewards against the simulator's own ``compute_reward`` of (ag_{t+1}, g) rebuilt from the index.

    FetchReach's achieved goal (the gripper) moves every step under random actions, so there a
    reward from ag_t would disagree on some samples (asserted below); FetchPush's object rarely
    moves, which checks the reached-goal branch on a second goal space.
    """
    gym.register_envs(gymnasium_robotics)
    env = make_env(env_id, num_envs=2, seed=1)
    torch.manual_seed(0)
    rollout = env.rollout(T, break_when_any_done=False)
    episodes = rollout_to_episodes(rollout)
    rb = EpisodeReplayBuffer(100 * T, T, env.family, relabel_probability=0.8)
    rb.extend(episodes)
    batch, info = rb.sample(4000, return_info=True)
    episode, frames = info["index"]
    e, t, t_future = episode[:, 0], frames[:, 0], frames[:, 2]
    ag = episodes["achieved_goal"]
    relabelled = batch[RELABELLED_KEY].unsqueeze(-1)
    goal = torch.where(relabelled, ag[e, t_future], episodes["desired_goal"][e, t])
    assert torch.equal(batch["desired_goal"], goal)
    compute_reward = env.simulators[0].compute_reward
    expected = compute_reward(ag[e, t + 1].double().numpy(), goal.double().numpy(), None).astype(np.float32)
    wrong = batch["next", "reward"].squeeze(-1).numpy() != expected
    assert not wrong.any(), f"{wrong.sum()} of {len(wrong)} rewards differ from compute_reward(ag_(t+1), g)"
    assert (expected == 0).any() and (expected == -1).any()
    if env_id == "FetchReach-v4":
        assert (ag[:, 1:] != ag[:, :-1]).any(-1).all()  # the gripper moves every step
        from_ag_t = compute_reward(ag[e, t].double().numpy(), goal.double().numpy(), None)
        assert (from_ag_t != expected).sum() > 100  # 367 of 4000 with this seed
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


@pytest.mark.filterwarnings("ignore:Got conflicting batch_sizes")  # the reference's sample(n * batch_size)
@pytest.mark.parametrize("max_draw", [1 << 16, 3 * 64])  # one draw for all, and draws of 3 batches
def test_sample_batches_are_one_draw_split(family, max_draw):
    """The loop's ``sample_batches(n)``: ``n`` batches of ``batch_size``, together one ``sample(n * batch_size)``
    drawn with the same seed (draws of ``max_draw`` transitions, chained), each a HER batch as ``sample`` makes."""
    rb = EpisodeReplayBuffer(100 * T, T, family, relabel_probability=0.8, batch_size=64)
    rb.extend(coded_episodes(30, 0))
    rb.max_draw = max_draw
    torch.manual_seed(3)
    batches = list(rb.sample_batches(10))
    assert len(batches) == 10 and all(b.batch_size == torch.Size([64]) for b in batches)
    together = torch.cat(batches)
    torch.manual_seed(3)
    per_draw = max_draw // 64
    reference = torch.cat([rb.sample(min(per_draw, 10 - s) * 64) for s in range(0, 10, per_draw)])
    assert (together == reference).all()
    relabelled = together[RELABELLED_KEY]
    g, t = together["desired_goal"][relabelled], together["observation"][relabelled][:, 1]
    assert (g[:, 1] > t).all() and torch.equal(g[:, 0], together["achieved_goal"][relabelled][:, 0])
    assert abs(relabelled.float().mean().item() - 0.8) < 0.06
    assert not torch.equal(batches[0]["observation"], batches[1]["observation"])  # distinct draws

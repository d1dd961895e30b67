"""The ensemble's TD loss and its per-cycle training inside :class:`VDSCurriculum`."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from vds_torchrl.curriculum.vds import VDSCurriculum
from vds_torchrl.envs.factory import make_env
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.objectives.ensemble import EnsembleTDLoss
from vds_torchrl.replay.her import RELABELLED_KEY

GAMMA = 0.98
MEMBERS, BATCH = 3, 32


@pytest.fixture
def maze():
    return make_env("vds_torchrl/MazeA-v0", num_envs=8, seed=0, max_episode_steps=10)


def random_batch(env, reward: float = -1.0) -> TensorDict:
    shape = (MEMBERS, BATCH)
    return TensorDict(
        {
            K.observation: torch.rand(*shape, env.observation_dim) * 2 - 1,
            K.desired_goal: torch.rand(*shape, env.goal_dim) * 2 - 1,
            K.action: torch.rand(*shape, env.action_dim) * 2 - 1,
            "next": {
                K.observation: torch.rand(*shape, env.observation_dim) * 2 - 1,
                K.reward: torch.full((*shape, 1), reward),
                K.terminated: torch.zeros(*shape, 1, dtype=torch.bool),
            },
        },
        batch_size=shape,
    )


def set_constant_target(ensemble, value: float) -> None:
    """Make every target net output ``value`` (zero last-layer weights, bias = value)."""
    last = max(ensemble.target_params["mlp"].keys(), key=int)
    ensemble.target_params["mlp", last, "weight"].data.zero_()
    ensemble.target_params["mlp", last, "bias"].data.fill_(value)


def test_target_uses_current_noise_free_actor_and_target_nets(maze, tiny_policy, tiny_ensemble) -> None:
    torch.manual_seed(0)
    policy, ensemble = tiny_policy(maze), tiny_ensemble(maze, MEMBERS)
    loss = EnsembleTDLoss(ensemble, policy, gamma=GAMMA)
    td = random_batch(maze)
    nxt = td.get("next")
    a_next = policy(TensorDict({K.observation: nxt[K.observation], K.desired_goal: td[K.desired_goal]}, td.batch_size))[
        K.action
    ]
    q_next = ensemble(nxt[K.observation], td[K.desired_goal], a_next, per_member=True, target=True)
    expected = (nxt[K.reward] + GAMMA * q_next).clamp(-1 / (1 - GAMMA), 0)
    torch.testing.assert_close(loss.value_target(td), expected)

    # not the exploration policy: noisy next actions give another target
    noisy = EpsilonGaussianExploration(maze.max_action, 0.2, 0.3)(
        policy(TensorDict({K.observation: nxt[K.observation], K.desired_goal: td[K.desired_goal]}, td.batch_size))
    )[K.action]
    q_noisy = ensemble(nxt[K.observation], td[K.desired_goal], noisy, per_member=True, target=True)
    assert not torch.allclose((nxt[K.reward] + GAMMA * q_noisy).clamp(-50, 0), expected)

    # online params do not enter the target; the *current* actor does (no stale copy)
    with torch.no_grad():
        for p in ensemble.params.values(True, True):
            p.mul_(3.0)
    torch.testing.assert_close(loss.value_target(td), expected)
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(0.5)
    assert not torch.allclose(loss.value_target(td), expected)


@pytest.mark.parametrize(("q_value", "reward", "expected"), [(100.0, 0.0, 0.0), (-1000.0, -1.0, -1 / (1 - GAMMA))])
def test_target_is_clipped(maze, tiny_policy, tiny_ensemble, q_value, reward, expected) -> None:
    ensemble = tiny_ensemble(maze, MEMBERS)
    loss = EnsembleTDLoss(ensemble, tiny_policy(maze), gamma=GAMMA)
    set_constant_target(ensemble, q_value)
    target = loss.value_target(random_batch(maze, reward))
    assert target.shape == (MEMBERS, BATCH, 1)
    torch.testing.assert_close(target, torch.full_like(target, expected))
    unclipped = EnsembleTDLoss(ensemble, tiny_policy(maze), gamma=GAMMA, clip_return=False)
    assert not torch.allclose(unclipped.value_target(random_batch(maze, reward)), target)


def test_loss_is_sum_of_member_mse(maze, tiny_policy, tiny_ensemble) -> None:
    ensemble = tiny_ensemble(maze, MEMBERS)
    loss = EnsembleTDLoss(ensemble, tiny_policy(maze), gamma=GAMMA)
    td = random_batch(maze)
    out = loss(td)
    pred = ensemble(td[K.observation], td[K.desired_goal], td[K.action], per_member=True)
    per_member = (pred - loss.value_target(td)).pow(2).mean(dim=(1, 2))
    torch.testing.assert_close(out["loss_value_members"], per_member.detach())
    torch.testing.assert_close(out["loss_value"], per_member.sum())
    # the agent's policy is neither a parameter nor state of the loss
    assert {id(p) for p in loss.parameters()} == {id(p) for p in ensemble.parameters()}
    assert not any(k.startswith("policy") for k in loss.state_dict())
    with pytest.raises(ValueError, match="one minibatch per member"):
        loss(td[0])


def stored(replay) -> TensorDict:
    """The raw ``[n_episodes, T + 1]`` frames in the buffer (no sampling transform)."""
    return replay.storage.get(torch.arange(len(replay)))


def make_curriculum(env, policy, ensemble, **kw) -> VDSCurriculum:
    kw = {"batch_size": BATCH, "n_batches": 3, "polyak": 0.95, **kw}
    return VDSCurriculum(ensemble, policy, gamma=GAMMA, n_candidates=4, **kw)


def test_members_get_independent_original_goal_minibatches(maze, tiny_policy, tiny_ensemble, filled_replay) -> None:
    torch.manual_seed(0)
    replay = filled_replay(maze, 4)
    curriculum = make_curriculum(maze, tiny_policy(maze), tiny_ensemble(maze, MEMBERS))
    seen = []
    forward = curriculum.loss.forward
    curriculum.loss.forward = lambda td: (seen.append(td.clone()), forward(td))[1]
    metrics = curriculum.train_cycle(replay)
    assert set(metrics) >= {"ensemble_loss"} and all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
    assert len(seen) == 3
    stored_goals = stored(replay)[K.desired_goal][:, 0]  # one original goal per stored episode
    for td in seen:
        assert td.batch_size == (MEMBERS, BATCH)
        assert not td[RELABELLED_KEY].any()  # no HER relabelling
        # every goal is an episode's original goal, and rewards are those of that goal
        goals = td[K.desired_goal].reshape(-1, 2)
        assert (goals[:, None] == stored_goals[None]).all(-1).any(1).all()
        reward = maze.family.reward(td["next", K.achieved_goal], td[K.desired_goal]).unsqueeze(-1)
        torch.testing.assert_close(td["next", K.reward], reward)
        obs = td[K.observation]
        for i in range(MEMBERS):
            for j in range(i + 1, MEMBERS):
                assert not torch.equal(obs[i], obs[j])


def test_train_cycle_updates_normalisers_then_targets(maze, tiny_policy, tiny_ensemble, filled_replay) -> None:
    torch.manual_seed(0)
    replay = filled_replay(maze, 2)
    ensemble = tiny_ensemble(maze, MEMBERS)
    curriculum = make_curriculum(maze, tiny_policy(maze), ensemble)
    target_before = ensemble.target_params.data.clone()
    curriculum.train_cycle(replay)
    # polyak 0.95 once per cycle, after the updates: target = 0.95 * old + 0.05 * new online
    torch.testing.assert_close(ensemble.target_params.data, target_before * 0.95 + ensemble.params.data * 0.05)
    # normalisers saw each new episode's T transitions once per member, drawn independently
    T = maze.max_episode_steps
    n_transitions = 2 * maze.num_envs * T
    torch.testing.assert_close(
        ensemble.normalizer.obs.count, torch.full((MEMBERS,), float(n_transitions), dtype=torch.float64)
    )
    assert not torch.equal(ensemble.normalizer.obs.sum[0], ensemble.normalizer.obs.sum[1])
    # the goal normaliser only sees original goals: its mean is near the episodes' goal mean
    goals = stored(replay)[K.desired_goal][:, 0]
    torch.testing.assert_close(ensemble.normalizer.goal.mean, goals.mean(0).expand(MEMBERS, 2), atol=0.15, rtol=0)
    # next cycle: only the newly stored episodes enter the normalisers
    replay.extend(stored(filled_replay(maze, 1)))
    curriculum.train_cycle(replay)
    expected = float(n_transitions + maze.num_envs * T)
    torch.testing.assert_close(ensemble.normalizer.obs.count, torch.full((MEMBERS,), expected, dtype=torch.float64))

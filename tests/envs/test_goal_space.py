"""Goal spaces of the box curricula: the box covers the env's own goals, and its points are valid goals."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv

from vds_torchrl.curriculum.teacher import GoalResetTransform
from vds_torchrl.envs.factory import make_env
from vds_torchrl.envs.goal_space import BoxGoalSpace, MazeGoalSpace
from vds_torchrl.keys import DEFAULT_KEYS as K

ROBOTICS = ["FetchReach-v4", "FetchPush-v4", "FetchPickAndPlace-v4", "HandManipulateBlockRotateZ-v1", "HandReach-v3"]


@pytest.fixture(scope="module")
def envs():
    made = {}
    yield made
    for env in made.values():
        env.close(raise_if_closed=False)


def _env(envs, env_id):
    if env_id not in envs:
        envs[env_id] = make_env(env_id, num_envs=2, seed=0)
    return envs[env_id]


@pytest.mark.parametrize("env_id", ROBOTICS)
def test_box_spans_the_env_goal_distribution(envs, env_id):
    env = _env(envs, env_id)
    space = env.goal_space()
    goals = env.sample_goal_candidates(500).reshape(-1, env.goal_dim)
    # the env's own goals map into the box and back onto themselves (fixed dims included)
    points = space.from_goals(goals)
    assert points.shape == (goals.shape[0], space.dim)
    assert (points >= 0).all() and (points <= 1).all()
    back = space.to_goals(points)
    if env_id == "HandReach-v3":  # a box fitted to the env's own goals (plus margin): nearly all inside it
        assert ((back - goals).abs().amax(-1) < 1e-5).double().mean() > 0.99
    elif space.quaternion is None:
        torch.testing.assert_close(back, goals, atol=1e-5, rtol=0)
    else:  # quaternion goals: rotation renormalised; RotateZ's goal position is the object's current one
        # (target_position="ignore": success ignores it), which differs by millimetres between copies
        torch.testing.assert_close(back[:, :3], goals[:, :3], atol=5e-3, rtol=0)
        torch.testing.assert_close(back[:, 3:].norm(dim=-1), torch.ones(len(back)), atol=1e-5, rtol=0)
    # the box is no larger than the goals need: its corners are reached by the env's goals
    assert torch.allclose(points.min(0).values, torch.zeros(space.dim), atol=0.15)
    assert torch.allclose(points.max(0).values, torch.ones(space.dim), atol=0.15)


def test_fetch_push_box_is_the_table_plane(envs):
    space = _env(envs, "FetchPush-v4").goal_space()
    assert space.dim == 2  # the goal height is the table's: not a dimension of the box
    goals = space.to_goals(torch.rand(100, 2))
    assert torch.allclose(goals[:, 2], goals[0, 2].expand(100))


def test_maze_points_in_walls_move_to_the_nearest_free_cell():
    env = make_env("vds_torchrl/MazeA-v0", num_envs=2, seed=0)
    space = env.goal_space()
    assert isinstance(space, MazeGoalSpace) and space.dim == 2
    points = torch.rand(4000, 2, generator=torch.Generator().manual_seed(0))
    goals = space.to_goals(points)
    assert env.family.is_free(goals).all()
    raw = points * 2 - 1
    free = env.family.is_free(raw)
    assert (~free).any()  # some points did fall into walls
    torch.testing.assert_close(goals[free], raw[free])  # free points are left where they are
    # a moved point goes no farther than the nearest free cell
    cell = 2.0 / 13
    assert ((goals[~free] - raw[~free]).norm(dim=-1) <= cell * 1.5).all()


def test_box_refuses_a_space_without_free_dimension():
    with pytest.raises(ValueError, match="no free dimension"):
        BoxGoalSpace(torch.zeros(3), torch.zeros(3))


def test_reset_transform_goals_reach_the_simulator_and_success(envs):
    env = _env(envs, "FetchReach-v4")
    space = env.goal_space()
    target = space.to_goals(torch.full((1, space.dim), 0.25)).squeeze(0)

    def propose(observation, env_goal):
        assert observation.shape == (env_goal.shape[0], env.observation_dim)
        return target.expand(env_goal.shape[0], -1)

    wrapped = TransformedEnv(env, GoalResetTransform(propose))
    td = wrapped.reset()
    torch.testing.assert_close(td[K.desired_goal], target.expand(2, -1))
    rollout = wrapped.rollout(3, break_when_any_done=False)
    torch.testing.assert_close(env.simulator_goals(), target.expand(2, -1))  # taken over at the first step
    expected = env.family.success(rollout[("next", K.achieved_goal)], target.expand(2, 3, -1))
    assert torch.equal(rollout[("next", K.is_success)].reshape(expected.shape), expected)
    assert wrapped.transform.recent_goals.shape == (4, env.goal_dim)  # two resets of 2 envs

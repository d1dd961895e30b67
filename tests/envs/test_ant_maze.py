"""The Ant mazes (issue 16): the project's reward convention, the goal override, fixed-length
episodes, the fixed start, the goal box, seeds, in-process and in worker processes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import check_env_specs

from vds_torchrl.envs.ant_maze import START_CELLS, SUCCESS_DISTANCE, AntMazeGoalEnv
from vds_torchrl.envs.factory import make_env

T = 30  # short episodes keep the MuJoCo Ant cheap; the registry's T is 500


@pytest.fixture(scope="module", params=[False, True], ids=["in_process", "workers"])
def umaze(request):
    env = make_env("AntMaze_UMaze-v5", num_envs=2, seed=0, max_episode_steps=T, workers=request.param)
    yield env
    env.close()


@pytest.fixture(scope="module")
def open_arena():
    env = make_env("AntMaze_Open-v5", num_envs=2, seed=0, max_episode_steps=T)
    yield env
    env.close()


def test_specs_and_dims(umaze, open_arena):
    for env in (umaze, open_arena):
        check_env_specs(env)
        td = env.reset()
        assert td["observation"].shape == (2, 107) and td["desired_goal"].shape == (2, 2)
        # the policy sees where the Ant is: (x, y) first, then the env's 105-d observation (which lacks it)
        assert torch.equal(td["observation"][:, :2], td["achieved_goal"])
        assert td["observation"].dtype == torch.float32 and td["is_success"].dtype == torch.bool


def test_family_reward_is_the_envs_own_reward_minus_one():
    """On random pairs, many within a hair of the 0.45 radius: family == env.compute_reward - 1."""
    env = make_env("AntMaze_UMaze-v5", num_envs=1, seed=0, max_episode_steps=T)
    sim = env.simulators[0]
    gen = torch.Generator().manual_seed(0)
    achieved = torch.rand(4000, 2, generator=gen, dtype=torch.float64) * 12 - 6
    direction = torch.nn.functional.normalize(torch.randn(4000, 2, generator=gen, dtype=torch.float64), dim=-1)
    radius = SUCCESS_DISTANCE + (torch.rand(4000, 1, generator=gen, dtype=torch.float64) - 0.5) * 1e-3
    desired = torch.cat([achieved[:2000] + direction[:2000] * radius[:2000], achieved[2000:].flip(0)])
    ours = env.family.reward(achieved.float(), desired.float())
    theirs = sim.compute_reward(achieved.float().numpy(), desired.float().numpy(), None) - 1.0
    np.testing.assert_array_equal(ours.numpy(), theirs.astype(np.float32))
    assert 0 < (ours == 0).sum() < 4000  # both outcomes occur
    env.close()


def test_rollout_reward_and_success_follow_the_family(umaze):
    rollout = umaze.rollout(T, break_when_any_done=False)
    fam = umaze.family
    ag, g = rollout["next", "achieved_goal"], rollout["next", "desired_goal"]
    torch.testing.assert_close(rollout["next", "reward"].squeeze(-1), fam.reward(ag, g))
    assert torch.equal(rollout["next", "is_success"].squeeze(-1), fam.success(ag, g))


def test_injected_goal_is_the_simulators_goal_and_decides_success(umaze):
    td = umaze.reset()
    goal = td["desired_goal"].clone()
    goal[0] = td["achieved_goal"][0]  # env 0: the goal under the Ant; env 1: its own goal
    td["desired_goal"] = goal
    td["action"] = torch.zeros(2, 8)
    out = umaze.step(td)["next"]
    torch.testing.assert_close(umaze.simulator_goals(), goal, rtol=0, atol=1e-6)
    assert out["is_success"][0].item() and out["reward"][0].item() == 0.0
    if isinstance(umaze, AntMazeGoalEnv):  # in-process: the target marker moved too
        site = umaze.simulators[0]
        marker = site.model.site_pos[site.target_site_id][:2]
        np.testing.assert_allclose(marker, goal[0].numpy(), atol=1e-6)


@pytest.mark.parametrize("env_id", list(START_CELLS))
def test_lean_ant_step_equals_the_envs_own_step(env_id):
    """Our step skips the Ant's locomotion reward (AntMaze discards it): observation, reward and success must
    still be the env's own, bit for bit, near the goal and away from it, and the skipped code must have left
    no state behind (random streams, goal, marker, simulation time)."""
    ours, twin = (AntMazeGoalEnv(env_id, num_envs=1, max_episode_steps=T) for _ in range(2))
    for env in (ours, twin):
        env.set_seed(3)
        env.reset()
    sim, twin_sim = ours.simulators[0], twin.simulators[0]
    rng = np.random.default_rng(0)
    outcomes = set()
    for t in range(60):
        if t % 20 == 0:  # a goal 0.3 from the Ant (success), then 3 away (failure), then near again
            goal = sim.ant_env.data.qpos[:2] + (0.3 if t != 20 else 3.0)
            for env, s in ((ours, sim), (twin, twin_sim)):
                env._set_simulator_goal(s, goal)
        action = rng.uniform(-1, 1, 8)
        obs, reward, success = ours._step_simulator(sim, action)
        twin_obs, twin_reward, _, _, info = twin_sim.step(action)
        for key in ("observation", "achieved_goal", "desired_goal"):
            np.testing.assert_array_equal(obs[key], twin_obs[key])
        assert reward == float(twin_reward) - 1.0 and success == info["success"]
        outcomes.add(success)
    assert outcomes == {True, False}
    for a, b in ((sim, twin_sim), (sim.ant_env, twin_sim.ant_env)):
        assert a.np_random.bit_generator.state == b.np_random.bit_generator.state
    np.testing.assert_array_equal(sim.goal, twin_sim.goal)
    np.testing.assert_array_equal(sim.ant_env.model.site_pos, twin_sim.ant_env.model.site_pos)
    assert sim.ant_env.data.time == twin_sim.ant_env.data.time
    for env in (ours, twin):
        env.close()


def test_episode_lasts_exactly_T_steps_when_the_goal_is_reached_early(umaze):
    """The goal sits under the Ant from step one; no termination, no new goal, truncation at T only."""
    td = umaze.reset()
    td["desired_goal"] = td["achieved_goal"].clone()
    still = TensorDictModule(lambda obs: torch.zeros(*obs.shape[:-1], 8), in_keys=["observation"], out_keys=["action"])
    rollout = umaze.rollout(T, still, tensordict=td, auto_reset=False, break_when_any_done=False)
    assert rollout.batch_size == (2, T)
    assert rollout["next", "is_success"][:, 0].all()  # reached at the first step ...
    assert torch.equal(rollout["next", "desired_goal"], rollout["desired_goal"][:, :1].expand(2, T, 2))  # ... kept
    truncated = rollout["next", "truncated"].squeeze(-1)
    assert not truncated[:, :-1].any() and truncated[:, -1].all()
    assert not rollout["next", "terminated"].any()


def test_episodes_start_in_the_start_cell(open_arena):
    for env, env_id in ((open_arena, "AntMaze_Open-v5"),):
        start = env.start_position()
        sim = env.simulators[0]
        np.testing.assert_allclose(start.numpy(), sim.maze.cell_rowcol_to_xy(np.array(START_CELLS[env_id])))
        for _ in range(5):
            ag = env.reset()["achieved_goal"]
            assert ((ag - start).abs() <= 1.0 + 1e-6).all()  # the env's +-1 position noise


def test_goal_box_is_the_free_cells_and_holds_the_envs_goals(umaze, open_arena):
    for env, half_width in ((umaze, 6.0), (open_arena, 10.0)):  # 3 x 3 and 5 x 3 free cells of 4 m
        space = env.goal_space()
        assert space.dim == 2
        assert space.low.tolist() == [-half_width, -6.0] and space.high.tolist() == [half_width, 6.0]
        goals = env.sample_goal_candidates(200).reshape(-1, 2)
        assert space.is_free(goals).all()
        projected = space.to_goals(torch.rand(500, 2))
        assert space.is_free(projected).all()
    # the U-maze's wall block (row 2, columns 1-2: x in [-6, 2], y in [-2, 2]) projects out of the wall
    wall = torch.tensor([[-4.0, 0.0], [0.0, 0.5]])
    space = umaze.goal_space()
    assert not space.is_free(wall).any()
    moved = space.project(wall)
    assert space.is_free(moved).all() and ((moved - wall).norm(dim=-1) <= 2.0 + 1e-3).all()


def test_rng_state_round_trip_replays_goals_starts_and_candidates(umaze):
    state = umaze.rng_state()
    first = umaze.reset(), umaze.sample_goal_candidates(8)
    umaze.set_rng_state(state)
    again = umaze.reset(), umaze.sample_goal_candidates(8)
    for key in ("desired_goal", "achieved_goal", "observation"):
        assert torch.equal(first[0][key], again[0][key])
    assert torch.equal(first[1], again[1])

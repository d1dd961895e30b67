"""Tests of the batched pure-torch mazes and their gymnasium wrappers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from vds_torchrl.envs.maze import (
    GRID_SIZE,
    MAZE_LAYOUTS,
    MazeEnv,
    MazeFamily,
    cell_centre,
    cell_index,
    maze_dynamics,
)
from vds_torchrl.keys import DEFAULT_KEYS

K = DEFAULT_KEYS
MAZES = ("A", "B", "C")


def _centre(row: int, col: int) -> torch.Tensor:
    return cell_centre(torch.tensor([row, col]))


@pytest.mark.parametrize(("maze", "count"), [("A", 100), ("B", 99), ("C", 97)])
def test_free_cell_counts(maze: str, count: int) -> None:
    fam = MazeFamily(maze)
    assert fam.num_free_cells == count
    assert sum(r.count(".") + r.count("S") for r in MAZE_LAYOUTS[maze]) == count
    # the border is all wall, which is what keeps positions inside [-1, 1]^2
    w = fam.layout
    assert w[0].all() and w[-1].all() and w[:, 0].all() and w[:, -1].all()


@pytest.mark.parametrize(("maze", "cell"), [("A", (1, 1)), ("B", (1, 11)), ("C", (11, 1))])
def test_start_positions(maze: str, cell: tuple[int, int]) -> None:
    env = MazeEnv(maze, num_envs=3)
    expected = torch.tensor([((c + 0.5) / 13) * 2 - 1 for c in cell])
    torch.testing.assert_close(env.start, expected)
    td = env.reset()
    torch.testing.assert_close(td[K.observation], expected.expand(3, 2))
    torch.testing.assert_close(td[K.achieved_goal], expected.expand(3, 2))
    assert tuple(cell_index(env.start).tolist()) == cell
    assert env.maze_name == maze and env.max_action == 1.0 and env.max_episode_steps == 50
    assert env.layout.shape == (13, 13) and env.layout.dtype == torch.bool


def test_cell_index_formula() -> None:
    idx = torch.arange(GRID_SIZE)
    assert torch.equal(cell_index(cell_centre(idx)), idx)
    assert cell_index(torch.tensor([-1.0, 1.0, -5.0, 5.0])).tolist() == [0, 12, 0, 12]


def test_wall_cancels_rest_of_step() -> None:
    # maze A: cell (1, 2) is free, (1, 3) is a wall; start at the centre of (1, 2), push +col
    fam = MazeFamily("A")
    assert not fam.layout[1, 2] and fam.layout[1, 3]
    env = MazeEnv("A", num_envs=1)
    env.reset()
    p0 = _centre(1, 2)
    env.set_positions(p0[None])
    boundary = -1 + 2 * 3 / 13  # left edge of column 3
    k = torch.arange(1, 11, dtype=torch.float32)
    # analytic expectation: number of sub-steps before the first one in the wall
    cand = p0[1] + k * 0.01
    n_ok = int((cand < boundary).to(torch.int32).cumprod(0).sum())
    assert 0 < n_ok < 10  # the wall is hit part-way through the step
    td = env.reset()
    env.set_positions(p0[None])
    td[K.action] = torch.tensor([[0.0, 1.0]])
    out = env.step(td)["next"]
    new = out[K.observation][0]
    assert new[0] == p0[0]
    torch.testing.assert_close(new[1], p0[1] + n_ok * torch.tensor(0.01), rtol=0, atol=1e-6)
    assert new[1] < boundary
    # pushing on: further steps are fully cancelled from the very first sub-step once
    # the next sub-step is already in the wall
    for _ in range(3):
        td = out.clone()
        td[K.action] = torch.tensor([[0.0, 1.0]])
        out = env.step(td)["next"]
    last = out[K.observation][0]
    assert last[1] < boundary and boundary - last[1] <= 0.01 + 1e-6
    # a diagonal push keeps nothing of the step, even the row component (whole step cancelled)
    before = last.clone()
    td = out.clone()
    td[K.action] = torch.tensor([[0.3, 1.0]])
    after = env.step(td)["next"][K.observation][0]
    assert torch.equal(after, before)


def test_cancel_is_not_a_slide() -> None:
    # position 0.002 before the wall and action (1, 1): the first sub-step enters the wall,
    # so the row coordinate must not move either
    wall = MazeFamily("A").layout.reshape(-1)
    boundary = -1 + 2 * 3 / 13
    p = torch.tensor([[float(_centre(1, 2)[0]), boundary - 0.002]])
    new = maze_dynamics(p, torch.tensor([[1.0, 1.0]]), wall)
    assert torch.equal(new, p)


@pytest.mark.parametrize("maze", MAZES)
def test_positions_stay_in_square_and_free(maze: str) -> None:
    torch.manual_seed(0)
    env = MazeEnv(maze, num_envs=256)
    env.set_seed(0)
    td = env.reset()
    for _ in range(200):
        # large actions (clipped by the env) make wall hits frequent
        td[K.action] = torch.randn(256, 2) * 3
        td = env.step(td)
        pos = td["next", K.observation]
        assert pos.abs().max() <= 1.0
        assert env.family.is_free(pos).all()
        td = td["next"].clone()


@pytest.mark.parametrize("maze", MAZES)
def test_goals_uniform_over_free_area(maze: str) -> None:
    fam = MazeFamily(maze)
    g = torch.Generator().manual_seed(123)
    n = 50_000
    goals = fam.sample_goals(n, g)
    assert goals.shape == (n, 2) and goals.dtype == torch.float32
    assert fam.is_free(goals).all()
    idx = cell_index(goals)
    flat = idx[:, 0] * GRID_SIZE + idx[:, 1]
    counts = torch.bincount(flat, minlength=GRID_SIZE * GRID_SIZE).double()
    free_flat = (~fam.layout).reshape(-1)
    assert counts[~free_flat].sum() == 0
    obs = counts[free_flat]
    exp = n / fam.num_free_cells
    chi2 = float(((obs - exp) ** 2 / exp).sum())
    dof = fam.num_free_cells - 1
    # Wilson-Hilferty: chi2_dof quantile ~ dof * (1 - 2/(9 dof) + z sqrt(2/(9 dof)))^3; z = 5 is generous
    z = 5.0
    thr = dof * (1 - 2 / (9 * dof) + z * math.sqrt(2 / (9 * dof))) ** 3
    assert chi2 < thr, (chi2, thr)
    # offsets uniform inside cells: fractional position within the cell ~ U(0, 1)
    frac = (goals + 1) * (GRID_SIZE / 2) - idx
    assert frac.min() >= 0 and frac.max() < 1
    torch.testing.assert_close(frac.mean(0), torch.full((2,), 0.5), atol=0.01, rtol=0)
    torch.testing.assert_close(frac.var(0), torch.full((2,), 1 / 12), atol=0.005, rtol=0)


def test_goal_sampler_seeded() -> None:
    fam = MazeFamily("B")
    a = fam.sample_goals(10, torch.Generator().manual_seed(5))
    b = fam.sample_goals(10, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    e1, e2 = MazeEnv("B", num_envs=4), MazeEnv("B", num_envs=4)
    e1.set_seed(7)
    e2.set_seed(7)
    assert torch.equal(e1.reset()[K.desired_goal], e2.reset()[K.desired_goal])


def test_reward_threshold_exact() -> None:
    fam = MazeFamily("A")
    ag = torch.zeros(4, 2)
    g = torch.tensor([[0.0999, 0.0], [0.1001, 0.0], [0.0, -0.0999], [0.0, 0.1001]])
    assert fam.reward(ag, g).tolist() == [0.0, -1.0, 0.0, -1.0]
    assert fam.success(ag, g).tolist() == [True, False, True, False]
    assert fam.distance_threshold == 0.1 and fam.goal_dim == 2
    # the env reports the same numbers for a goal placed next to the (static) position
    env = MazeEnv("A", num_envs=4)
    td = env.reset()
    pos = td[K.observation]
    td[K.desired_goal] = pos + g
    td[K.action] = torch.zeros(4, 2)
    nxt = env.step(td)["next"]
    assert nxt[K.reward].squeeze(-1).tolist() == [0.0, -1.0, 0.0, -1.0]
    assert nxt[K.is_success].squeeze(-1).tolist() == [True, False, True, False]


@pytest.mark.parametrize("maze", MAZES)
def test_batched_step_equals_single_env(maze: str) -> None:
    b = 8
    torch.manual_seed(1)
    env = MazeEnv(maze, num_envs=b)
    ones = [MazeEnv(maze, num_envs=1) for _ in range(b)]
    for one in ones:
        one.reset()
    td = env.reset()
    for _ in range(30):
        td[K.action] = torch.rand(b, 2) * 2.4 - 1.2
        td = env.step(td)
        nxt = td["next"]
        prev = td.exclude("next")
        for i, one in enumerate(ones):
            one.set_positions(prev[K.observation][i : i + 1])
            one._steps = env._steps[i : i + 1] - 1
            out = one.step(prev[i : i + 1].clone())["next"]
            for key in (K.observation, K.achieved_goal, K.desired_goal, K.reward, K.is_success, K.done, K.truncated):
                assert torch.equal(out[key][0], nxt[key][i]), (key, i)
        td = nxt.clone()


def test_goal_override_contract() -> None:
    env = MazeEnv("A", num_envs=3)
    td = env.reset()
    pos = td[K.observation]
    # far goals -> -1, then goals on the agent -> 0
    td[K.desired_goal] = -pos
    td[K.action] = torch.zeros(3, 2)
    out = env.step(td.clone())["next"]
    assert (out[K.reward] == -1).all() and not out[K.is_success].any()
    assert torch.equal(out[K.desired_goal], -pos)
    td2 = out.clone()
    td2[K.desired_goal] = out[K.observation].clone()
    td2[K.action] = torch.zeros(3, 2)
    out2 = env.step(td2)["next"]
    assert (out2[K.reward] == 0).all() and out2[K.is_success].all()
    assert torch.equal(env.goal, out2[K.desired_goal])
    # without a goal in the input the stored goal is kept
    out3 = env.step(env.full_action_spec.zero())["next"]
    assert torch.equal(out3[K.desired_goal], out2[K.desired_goal])


def test_truncation_and_rollout_specs() -> None:
    env = MazeEnv("B", num_envs=5, max_episode_steps=50)
    check_env_specs(env)
    roll = env.rollout(50, break_when_any_done=False)
    assert roll.shape == (5, 50)
    trunc = roll["next", K.truncated].squeeze(-1)
    assert trunc[:, -1].all() and not trunc[:, :-1].any()
    assert torch.equal(roll["next", K.done], roll["next", K.truncated])
    assert not roll["next", K.terminated].any()
    assert roll["next", K.reward].dtype == torch.float32 and roll["next", K.reward].shape == (5, 50, 1)
    # reward/success recomputable from the stored goals (what HER relies on)
    fam = env.family
    torch.testing.assert_close(
        fam.reward(roll["next", K.achieved_goal], roll["next", K.desired_goal]).unsqueeze(-1),
        roll["next", K.reward],
    )
    # auto-reset past the horizon: episodes restart at the start cell with fresh goals
    long = env.rollout(120, break_when_any_done=False)
    torch.testing.assert_close(long[:, 50][K.observation], env.start.expand(5, 2))
    assert long["next", K.truncated].squeeze(-1)[:, 99].all()
    assert not long["next", K.truncated].squeeze(-1)[:, 100:].any()


def test_partial_reset() -> None:
    env = MazeEnv("C", num_envs=4)
    td = env.reset()
    goals0 = td[K.desired_goal].clone()
    td[K.action] = torch.tensor([[-1.0, 1.0]]).expand(4, 2)
    td = env.step(td)["next"].clone()
    moved = td[K.observation].clone()
    assert not torch.equal(moved[0], env.start)
    td["_reset"] = torch.tensor([[True], [False], [True], [False]])
    out = env.reset(td)
    assert torch.equal(out[K.observation][0], env.start) and torch.equal(out[K.observation][2], env.start)
    assert torch.equal(out[K.observation][1], moved[1]) and torch.equal(out[K.observation][3], moved[3])
    assert torch.equal(out[K.desired_goal][1], goals0[1])
    assert not torch.equal(out[K.desired_goal][0], goals0[0])
    assert env._steps.tolist() == [0, 1, 0, 1]


def test_nested_keys() -> None:
    keys = DEFAULT_KEYS.set_keys(observation=("obs", "state"), achieved_goal=("obs", "ag"))
    env = MazeEnv("A", num_envs=2, keys=keys)
    check_env_specs(env)
    roll = env.rollout(5)
    assert roll["next", "obs", "state"].shape == (2, 5, 2)


def test_gym_ids() -> None:
    import gymnasium as gym

    from vds_torchrl.envs.maze_gym import register_maze_gym_envs

    ids = register_maze_gym_envs()
    assert register_maze_gym_envs() == ids  # idempotent
    for maze, env_id in zip(MAZES, ids):
        env = gym.make(env_id)
        assert env.spec.max_episode_steps == 50
        obs, info = env.reset(seed=0)
        assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
        np.testing.assert_allclose(obs["observation"], MazeFamily(maze).start.numpy())
        n = 0
        while True:
            obs, rew, term, trunc, info = env.step(env.action_space.sample())
            n += 1
            assert not term and "is_success" in info
            r = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
            assert rew == r
            if trunc:
                break
        assert n == 50
        # vectorised compute_reward
        ag = np.zeros((3, 2))
        g = np.array([[0.0999, 0], [0.1001, 0], [0.5, 0.5]])
        assert env.unwrapped.compute_reward(ag, g, None).tolist() == [0.0, -1.0, -1.0]
    # the gym env follows the same dynamics as the batched env
    genv = gym.make(ids[0]).unwrapped
    tenv = MazeEnv("A", num_envs=1)
    genv.reset(seed=1)
    tenv.reset()
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        gobs, *_ = genv.step(a)
        td = tenv.full_action_spec.zero()
        td[K.action] = torch.from_numpy(a)[None]
        tobs = tenv.step(td)["next", K.observation][0].numpy()
        np.testing.assert_array_equal(gobs["observation"], tobs)


def test_import_vds_torchrl_alone_registers_the_maze_ids() -> None:
    """A fresh interpreter: ``import vds_torchrl`` and nothing else makes ``gym.make`` work."""
    import subprocess
    import sys

    code = "import gymnasium as gym, vds_torchrl; e = gym.make('vds_torchrl/MazeA-v0'); print(e.reset(seed=0)[0]['observation'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    np.testing.assert_allclose(np.array(out.stdout.strip()[1:-1].split(), float), MazeFamily("A").start.numpy())

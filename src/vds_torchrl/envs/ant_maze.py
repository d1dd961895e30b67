"""gymnasium-robotics Ant mazes (``AntMaze_UMaze-v5``, ``AntMaze_Open-v5``) as batched goal envs.

The paper's two Ant tasks (borrowed from GoalGAN) as this project runs every goal task:

* fixed-length episodes: ``continuing_task=True`` (no termination at the goal) and
  ``reset_target=False`` (the goal stays where it is when reached), truncated at ``T``;
* a fixed start cell, as in GoalGAN and the 2-d mazes (one end of the U; the arena's
  centre), with the env's own +-1 position noise; goals from the env's own distribution
  (a uniform free cell plus +-1 noise) unless a curriculum injects one;
* the policy's observation is the Ant's (x, y) followed by the env's 105-d ``observation``
  (which leaves the position out: without it no policy could know where it is in the maze);
* the project's reward: ``-1`` unless ``||ag - g|| <= 0.45``, ``0`` at success (the env's
  0/1 reward minus one; :class:`~vds_torchrl.envs.families.InclusiveDistanceFamily` in torch);
* goal override: the step's ``desired_goal`` becomes the simulator's goal and its target
  marker, and the reward and success are computed against the simulator's goal (as the env's
  own step computes them: equal bit for bit, tested), so they follow the curriculum.

Everything else (batching, specs, worker processes, seeds, exact resume) is
:class:`~vds_torchrl.envs.robotics.RoboticsGoalEnv`'s.
"""

from __future__ import annotations

import contextlib
import os

import gymnasium as gym
import numpy as np
import torch

from vds_torchrl.envs.families import GoalFamily, InclusiveDistanceFamily
from vds_torchrl.envs.robotics import RoboticsGoalEnv

#: start cell (row, col) of each Ant maze: one end of the U; the centre of the open arena
START_CELLS: dict[str, tuple[int, int]] = {"AntMaze_UMaze-v5": (1, 1), "AntMaze_Open-v5": (2, 3)}
SUCCESS_DISTANCE = 0.45  # gymnasium-robotics' goal radius of the mazes


class AntMazeGoalEnv(RoboticsGoalEnv):
    """``num_envs`` Ant mazes batched along dim 0 (see the module docstring for the task's definition)."""

    observe_achieved_goal = True  # the env's observation has no (x, y)

    def __init__(self, env_id: str, *args, **kwargs) -> None:
        if env_id not in START_CELLS:
            raise ValueError(f"{env_id}: not an Ant maze of this project ({', '.join(START_CELLS)})")
        self._start_cell = np.asarray(START_CELLS[env_id])
        super().__init__(env_id, *args, **kwargs)

    def _make_simulator(self, env_id: str) -> gym.Env:
        env = gym.make(env_id, continuing_task=True, reset_target=False, reward_type="sparse")
        # gymnasium-robotics writes the maze's MuJoCo XML to a temporary file per env and never removes
        # it; the model is loaded by now (a goal-space figure builds ~175 of these envs)
        with contextlib.suppress(OSError, AttributeError):
            os.remove(env.unwrapped.tmp_xml_file_path)
        return env

    def _make_family(self, sim) -> GoalFamily:
        return InclusiveDistanceFamily(2, SUCCESS_DISTANCE)

    def _set_simulator_goal(self, sim, goal: np.ndarray) -> None:
        if not np.array_equal(sim.goal, goal):
            sim.goal = goal.copy()
            sim.update_target_site_pos()  # the marker follows the goal (rendering)

    def _reset_simulator(self, sim) -> dict:
        return sim.reset(options={"reset_cell": self._start_cell})[0]

    def _current_obs(self, sim) -> dict:
        return sim._get_obs(sim.ant_env._get_obs())

    def _step_simulator(self, sim, action: np.ndarray) -> tuple[dict, float, bool]:
        # AntMaze's step is the Ant's step, whose locomotion reward, health check and info AntMaze throws
        # away, then the maze's goal reward. Here: the Ant's simulation and observation only, then the goal
        # reward (~80 of the ~480 us an Ant step costs; tested equal to the env's step). With
        # reset_target=False the maze never moves its goal during an episode, so nothing else is skipped.
        if sim.render_mode == "human":  # the env renders inside its step
            obs, reward, _, _, info = sim.step(action)
            return obs, float(reward) - 1.0, bool(info["success"])  # the env's 0/1 -> the project's -1/0
        ant = sim.ant_env
        ant.do_simulation(action, ant.frame_skip)
        ant_obs = ant._get_obs()
        achieved = ant_obs[:2]
        success = bool(np.linalg.norm(achieved - sim.goal) <= SUCCESS_DISTANCE)
        # views and the live goal, not the env's copies: _obs_td copies them at once, and a new goal replaces
        # sim.goal rather than writing into it
        obs = {"observation": ant_obs[2:], "achieved_goal": achieved, "desired_goal": sim.goal}
        return obs, float(success) - 1.0, success

    def _is_success(self, sim, obs: dict) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) <= SUCCESS_DISTANCE)

    def _sample_simulator_goals(self, sim, n: int, rng: np.random.Generator) -> np.ndarray:
        # the env's generate_target_goal + add_xy_position_noise, vectorised: a uniform goal cell plus noise
        cells = np.stack(sim.maze.unique_goal_locations)
        noise = sim.position_noise_range * sim.maze.maze_size_scaling
        return cells[rng.integers(0, len(cells), size=n)] + rng.uniform(-noise, noise, size=(n, 2))

    def goal_space(self):
        """The free cells of the maze in (x, y), each a ``maze_size_scaling`` square; walls project out."""
        from vds_torchrl.envs.goal_space import CellGoalSpace

        maze = self._sims[0].maze
        centres = torch.as_tensor(np.stack(free_cell_centres(maze)), dtype=torch.float32)
        half = maze.maze_size_scaling / 2.0
        cell_low, cell_high = centres - half, centres + half
        return CellGoalSpace(cell_low.min(0).values, cell_high.max(0).values, cell_low, cell_high)

    def start_position(self) -> torch.Tensor:
        """``[2]``: the (x, y) centre of the start cell (the reset adds the env's +-1 noise)."""
        xy = self._sims[0].maze.cell_rowcol_to_xy(self._start_cell)
        return torch.as_tensor(xy, dtype=torch.float32)

    def wall_layout(self) -> np.ndarray:
        """``[rows, cols]`` bool: the maze map's walls (row 0 at the top, i.e. the largest y)."""
        return np.array([[cell == 1 for cell in row] for row in self._sims[0].maze.maze_map])

    def rng_state(self) -> dict:
        state = super().rng_state()
        state["ants"] = [sim.ant_env.np_random.bit_generator.state for sim in self._sims]
        return state

    def set_rng_state(self, state: dict) -> None:
        super().set_rng_state(state)
        for sim, ant_state in zip(self._sims, state["ants"], strict=True):
            sim.ant_env.np_random.bit_generator.state = ant_state


def free_cell_centres(maze) -> list[np.ndarray]:
    """(x, y) centres of every non-wall cell of a gymnasium-robotics ``Maze``."""
    return [
        maze.cell_rowcol_to_xy(np.array([i, j]))
        for i, row in enumerate(maze.maze_map)
        for j, cell in enumerate(row)
        if cell != 1
    ]

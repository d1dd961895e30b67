"""Gymnasium wrappers of the mazes, registered as ``vds_torchrl/Maze{A,B,C}-v0``.

They share :func:`~vds_torchrl.envs.maze.maze_dynamics` and :class:`~vds_torchrl.envs.maze.MazeFamily`
with the batched :class:`~vds_torchrl.envs.maze.MazeEnv`, so both behave identically.
Truncation at 50 steps comes from gymnasium's ``TimeLimit`` (``max_episode_steps`` of
the registration), as for gymnasium-robotics goal envs.

``import vds_torchrl`` registers the ids (idempotently), as ``import gymnasium_robotics`` does for its own.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from vds_torchrl.envs.maze import N_SUBSTEPS, MazeFamily, maze_dynamics
from vds_torchrl.envs.registry import ENVS, EnvFamily, maze_letter, register_gym_ids

__all__ = ["MAZE_GYM_IDS", "MazeGoalEnv", "register_maze_gym_envs"]

#: maze letter -> gymnasium id, from the env registry
MAZE_GYM_IDS: dict[str, str] = {maze_letter(s): s.id for _, s in ENVS.items() if s.family is EnvFamily.maze}


class MazeGoalEnv(gym.Env):
    """Single point-maze env with gymnasium-robotics style dict observations.

    Observations ``observation``, ``achieved_goal``, ``desired_goal`` (float32, 2-d);
    ``info["is_success"]``; :meth:`compute_reward` is vectorised over leading dims.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, maze: str = "A") -> None:
        super().__init__()
        self.family = MazeFamily(maze)
        self.maze_name = maze
        self.max_action = 1.0
        box = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = gym.spaces.Dict(observation=box, achieved_goal=box, desired_goal=box)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._wall_flat = self.family.layout.reshape(-1).contiguous()
        self._substep_k = torch.arange(1, N_SUBSTEPS + 1, dtype=torch.float32)[:, None]
        self._generator = torch.Generator()
        self._generator.manual_seed(int(np.random.SeedSequence().generate_state(1)[0]))
        self._position = self.family.start.clone()[None]
        self._goal = torch.zeros(1, 2)

    def _obs(self) -> dict[str, np.ndarray]:
        pos = self._position[0].numpy().copy()
        return {"observation": pos, "achieved_goal": pos.copy(), "desired_goal": self._goal[0].numpy().copy()}

    def _info(self) -> dict[str, Any]:
        return {"is_success": float(self.family.success(self._position, self._goal)[0])}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start at the S cell centre with a goal uniform over the free area."""
        super().reset(seed=seed)
        if seed is not None:
            self._generator.manual_seed(int(seed))
        self._position = self.family.start.clone()[None]
        self._goal = self.family.sample_goals(1, self._generator)
        return self._obs(), self._info()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Move by up to 10 sub-steps of ``0.01 * clip(a)``; never terminates (TimeLimit truncates)."""
        a = torch.as_tensor(np.asarray(action, dtype=np.float32)).reshape(1, 2)
        self._position = maze_dynamics(self._position, a, self._wall_flat, self._substep_k)
        obs = self._obs()
        info = self._info()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        return obs, reward, False, False, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """``-(||ag - g|| > 0.1)`` over any leading shape (float64 distance, like the family)."""
        d = np.linalg.norm(np.asarray(achieved_goal, np.float64) - np.asarray(desired_goal, np.float64), axis=-1)
        return -(d > self.family.distance_threshold).astype(np.float32)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> bool:
        """The mazes never terminate."""
        return False

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> bool:
        """Truncation is left to gymnasium's ``TimeLimit``."""
        return False


def register_maze_gym_envs() -> list[str]:
    """Register ``vds_torchrl/Maze{A,B,C}-v0`` with gymnasium (safe to call repeatedly); returns the ids."""
    return register_gym_ids()

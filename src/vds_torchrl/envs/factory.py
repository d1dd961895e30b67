"""One factory from an env id to a batched TorchRL goal env; the families come from the registry."""

from __future__ import annotations

import torch
from torchrl.envs import EnvBase

from vds_torchrl.envs.registry import EnvFamily, maze_letter, spec_for_id
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys


def make_env(
    env_id: str,
    num_envs: int = 2,
    seed: int | None = None,
    max_episode_steps: int | None = None,
    device: str | torch.device = "cpu",
    keys: GoalKeys = DEFAULT_KEYS,
    workers: bool = False,
) -> EnvBase:
    """Build ``num_envs`` batched copies of a registered goal env, seeded with ``seed``.

    Every returned env exposes ``family`` (vectorised reward/success),
    ``max_episode_steps`` and ``max_action``, and follows the goal-override contract.
    ``workers=True`` steps each gymnasium-robotics copy in its own process (torchrl ``ParallelEnv``).
    """
    spec = spec_for_id(env_id)
    t = max_episode_steps or spec.max_episode_steps
    if spec.family is EnvFamily.maze:
        if workers:
            raise ConfigError(f"env.workers=true: {env_id} is one batched torch env already; set env.workers=false")
        from vds_torchrl.envs.maze import MazeEnv

        env = MazeEnv(maze_letter(spec), num_envs=num_envs, max_episode_steps=t, device=device, keys=keys)
    elif workers:
        from vds_torchrl.envs.workers import WorkerGoalEnv

        env = WorkerGoalEnv(env_id, num_envs=num_envs, max_episode_steps=t, device=device, keys=keys)
    else:
        env = simulator_env_class(env_id)(env_id, num_envs=num_envs, max_episode_steps=t, device=device, keys=keys)
    if seed is not None:
        env.set_seed(seed)
    return env


def simulator_env_class(env_id: str) -> type:
    """The in-process batched env class of a gymnasium-robotics task (also what each env worker holds)."""
    if spec_for_id(env_id).family is EnvFamily.ant_maze:
        from vds_torchrl.envs.ant_maze import AntMazeGoalEnv

        return AntMazeGoalEnv
    from vds_torchrl.envs.robotics import RoboticsGoalEnv

    return RoboticsGoalEnv

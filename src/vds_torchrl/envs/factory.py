"""One factory from an env id to a batched TorchRL goal env."""

from __future__ import annotations

import torch
from torchrl.envs import EnvBase

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

ROBOTICS_IDS = (
    "FetchReach-v4",
    "FetchPush-v4",
    "FetchPickAndPlace-v4",
    "FetchSlide-v4",
    "HandReach-v3",
    "HandManipulateBlock-v1",
    "HandManipulateBlockRotateParallel-v1",
    "HandManipulateBlockRotateXYZ-v1",
    "HandManipulateBlockRotateZ-v1",
    "HandManipulateEgg-v1",
    "HandManipulateEggRotate-v1",
    "HandManipulatePen-v1",
    "HandManipulatePenRotate-v1",
)
MAZE_IDS = {"vds_torchrl/MazeA-v0": "A", "vds_torchrl/MazeB-v0": "B", "vds_torchrl/MazeC-v0": "C"}
SUPPORTED_IDS = (*ROBOTICS_IDS, *MAZE_IDS)


def make_env(
    env_id: str,
    num_envs: int = 2,
    seed: int | None = None,
    max_episode_steps: int | None = None,
    device: str | torch.device = "cpu",
    keys: GoalKeys = DEFAULT_KEYS,
    workers: bool = False,
) -> EnvBase:
    """Build ``num_envs`` batched copies of a supported goal env, seeded with ``seed``.

    Every returned env exposes ``family`` (vectorised reward/success),
    ``max_episode_steps`` and ``max_action``, and follows the goal-override contract.
    ``workers=True`` steps each gymnasium-robotics copy in its own process (torchrl ``ParallelEnv``).
    """
    if workers and env_id in MAZE_IDS:
        raise ValueError(f"{env_id} is one batched torch env already: set env.workers=false for the mazes")
    if workers and env_id in ROBOTICS_IDS:
        from vds_torchrl.envs.workers import WorkerGoalEnv

        env = WorkerGoalEnv(env_id, num_envs=num_envs, max_episode_steps=max_episode_steps, device=device, keys=keys)
    elif env_id in MAZE_IDS:
        from vds_torchrl.envs.maze import MazeEnv

        env = MazeEnv(
            MAZE_IDS[env_id], num_envs=num_envs, max_episode_steps=max_episode_steps or 50, device=device, keys=keys
        )
    elif env_id in ROBOTICS_IDS:
        from vds_torchrl.envs.robotics import RoboticsGoalEnv

        env = RoboticsGoalEnv(env_id, num_envs=num_envs, max_episode_steps=max_episode_steps, device=device, keys=keys)
    else:
        raise ValueError(f"unknown env id {env_id!r}; choose one of {', '.join(SUPPORTED_IDS)}")
    if seed is not None:
        env.set_seed(seed)
    return env

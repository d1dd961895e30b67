"""The env registry: every task ``env=<name>`` can choose, with its id, family, T and schedule.

This is the one list of tasks: ``conf/env/<name>.yaml`` builds on the schema stored from each
entry, :func:`~vds_torchrl.envs.factory.make_env` dispatches on ``family``, ``vds-plot`` orders
its tables in this order and the tests parametrise over it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from vds_torchrl.errors import ConfigError
from vds_torchrl.registry import Registry


class EnvFamily(str, Enum):
    """How an env is built: gymnasium-robotics simulators (Fetch/Hand, the Ant mazes), or the batched torch mazes."""

    robotics = "robotics"
    ant_maze = "ant_maze"
    maze = "maze"


@dataclass(frozen=True)
class EnvSpec:
    """One task: ``env=<name>`` selects it."""

    name: str  # config choice and label in run names and plots
    id: str  # gymnasium id (the mazes are registered by ``import vds_torchrl``)
    family: EnvFamily
    max_episode_steps: int  # T of the paper's setup
    n_cycles: int  # cycles per epoch (Baselines: 10 for FetchReach and the mazes)
    n_epochs: int  # default training length
    group: str  # panel group of the paper (fetch, hand, maze, ant)


ENVS: Registry[EnvSpec] = Registry("env", "env")


def _add(name: str, env_id: str, family: EnvFamily, t: int, n_cycles: int, n_epochs: int, group: str) -> None:
    ENVS.register(name, EnvSpec(name, env_id, family, t, n_cycles, n_epochs, group))


_R, _M, _A = EnvFamily.robotics, EnvFamily.maze, EnvFamily.ant_maze
_add("fetch_reach", "FetchReach-v4", _R, 50, 10, 5, "fetch")
_add("fetch_push", "FetchPush-v4", _R, 50, 50, 50, "fetch")
_add("fetch_pick_and_place", "FetchPickAndPlace-v4", _R, 50, 50, 50, "fetch")
_add("fetch_slide", "FetchSlide-v4", _R, 50, 50, 50, "fetch")
_add("hand_reach", "HandReach-v3", _R, 50, 50, 50, "hand")
_add("hand_manipulate_block", "HandManipulateBlock-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_block_rotate_parallel", "HandManipulateBlockRotateParallel-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_block_rotate_xyz", "HandManipulateBlockRotateXYZ-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_block_rotate_z", "HandManipulateBlockRotateZ-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_egg", "HandManipulateEgg-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_egg_rotate", "HandManipulateEggRotate-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_pen", "HandManipulatePen-v1", _R, 100, 50, 50, "hand")
_add("hand_manipulate_pen_rotate", "HandManipulatePenRotate-v1", _R, 100, 50, 50, "hand")
_add("maze_a", "vds_torchrl/MazeA-v0", _M, 50, 10, 50, "maze")
_add("maze_b", "vds_torchrl/MazeB-v0", _M, 50, 10, 50, "maze")
_add("maze_c", "vds_torchrl/MazeC-v0", _M, 50, 10, 50, "maze")
# T = 500 (gymnasium's limit is 700): the U-maze's farthest goal is ~24 m of corridor from the start, 480 steps
# of dt = 0.05 s at 1 m/s; an epoch is 10 cycles x 2 envs x 500 = 10k env steps, 30 epochs = 300k (issue 16)
_add("ant_umaze", "AntMaze_UMaze-v5", _A, 500, 10, 30, "ant")
_add("ant_open", "AntMaze_Open-v5", _A, 500, 10, 30, "ant")


def spec_for_id(env_id: str) -> EnvSpec:
    """The registry entry of a gymnasium id (one-line ConfigError if none)."""
    for _, spec in ENVS.items():
        if spec.id == env_id:
            return spec
    raise ConfigError(f"env.id={env_id}: unknown env id; choose one of {', '.join(s.id for _, s in ENVS.items())}")


def maze_letter(spec: EnvSpec) -> str:
    """``vds_torchrl/MazeB-v0`` -> ``B``."""
    return spec.id.split("/Maze")[1][0]


def register_gym_ids() -> list[str]:
    """Register the maze ids with gymnasium (idempotent); ``import vds_torchrl`` calls it.

    Only the entry point string is registered, so this imports gymnasium, not torch.
    """
    import gymnasium as gym

    ids = []
    for _, spec in ENVS.items():
        if spec.family is EnvFamily.maze:
            if spec.id not in gym.registry:
                gym.register(
                    id=spec.id,
                    entry_point="vds_torchrl.envs.maze_gym:MazeGoalEnv",
                    kwargs={"maze": maze_letter(spec)},
                    max_episode_steps=spec.max_episode_steps,
                )
            ids.append(spec.id)
    return ids

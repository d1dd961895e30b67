"""The data of the Ant maze goal-space figures (``env=ant_umaze``, ``env=ant_open``).

The same three maps as the 2-d mazes (:mod:`vds_torchrl.viz.goal_maps`), over the maze's free
cells in ``(x, y)`` metres:

(i)   last-step success of the current deterministic policy per lattice goal: one fresh Ant
      per free goal, rolled out for ``T`` steps from the start cell (with the env's +-1 m
      reset noise), the goal set through the goal-override contract
      (:func:`~vds_torchrl.viz.goal_maps.policy_success`);
(ii)  ``Q(s0, pi(s0, g), g)``: ``s0`` is the observation of a fresh reset of the training env
      (the Ant's observation does not hold its position), the ensemble mean with VDS, else the critic;
(iii) the curriculum's goal distribution over the free lattice goals, with the last 50 training goals.

The lattice: pixel centres over the goal box, the same number of pixels per maze cell on
both axes (square pixels whose edges fall on the cell edges, so every pixel lies in one
cell: free or wall), at most ``min(grid, max_grid)`` pixels along the longer side. The
default cap :data:`ANT_MAX_GRID` = 15 gives 15 x 15 pixels on the U-maze (175 free goals,
0.8 m each) and 15 x 9 on the open arena (135 goals, 1.33 m). Cost: one MuJoCo Ant per free
goal for ``T`` = 500 steps: the U-maze figure at the default is 87.5k Ant steps, measured once
at 114 s (about 0.7 GB more memory at its peak) on this project's 2-core CPU while a training
sweep shared it; the open arena's 135 goals cost about 3/4 of that. ``viz.every`` is off by default.
Everything random it touches is restored (:func:`~vds_torchrl.viz.goal_maps.preserved_rng`),
so a run with figures trains exactly as one without.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from vds_torchrl.viz.goal_maps import (
    lattice_panels,
    preserved_rng,
)

__all__ = ["ANT_MAX_GRID", "AntGoalMaps", "ant_goal_maps", "ant_lattice", "is_ant_maze"]

ANT_MAX_GRID = 15  # pixels along the longer side at most: each free pixel costs one Ant rolled T steps


@dataclass
class AntGoalMaps:
    """The three Ant maps on a ``[ny, nx]`` lattice; entry ``[i, j]`` is goal ``(x_axis[j], y_axis[i])``.

    Row ``i`` grows with ``y``, so the arrays draw with ``origin="lower"``. ``success``, ``q``
    and ``probability`` are NaN at goals inside walls; ``probability`` sums to 1 over the rest.
    """

    env_id: str
    x_axis: np.ndarray  # [nx] goal x (m) of each column
    y_axis: np.ndarray  # [ny] goal y (m) of each row
    goals: np.ndarray  # [ny, nx, 2] (x, y)
    free: np.ndarray  # [ny, nx] bool: goal lies in a free cell
    success: np.ndarray  # [ny, nx] 0/1 last-step success of the deterministic policy
    q: np.ndarray  # [ny, nx] Q(s0, pi(s0, g), g): ensemble mean or critic
    probability: np.ndarray  # [ny, nx] goal distribution over the free lattice goals
    std: np.ndarray | None  # [ny, nx] ensemble std (None without an ensemble)
    q_label: str
    distribution_label: str
    recent_goals: np.ndarray  # [n <= 50, 2] last training goals, oldest first
    start: np.ndarray  # [2] (x, y) centre of the start cell (resets add +-1 m noise)
    extent: tuple[float, float, float, float]  # (left, right, bottom, top) of the lattice: the goal box
    layout: np.ndarray  # [rows, cols] bool walls, row 0 at the top (largest y)
    wall_extent: tuple[float, float, float, float]  # (left, right, bottom, top) of the whole layout


def is_ant_maze(env) -> bool:
    """An Ant maze env, in process or in worker processes (``env.workers=true``)."""
    from vds_torchrl.envs.ant_maze import START_CELLS, AntMazeGoalEnv

    return isinstance(env, AntMazeGoalEnv) or getattr(env, "env_id", None) in START_CELLS


def _ask(env, method: str):
    """``env.<method>()``, asked of the first worker when the simulators live in worker processes."""
    if hasattr(env, "_call"):  # WorkerGoalEnv: every copy has the same maze
        return env._call(method, [((), {})] * env.num_workers)[0]
    return getattr(env, method)()


def ant_lattice(space, grid: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(x_axis [nx], y_axis [ny], goals [ny, nx, 2])``: cell-aligned pixel centres over ``space``'s box.

    ``space`` is the env's :class:`~vds_torchrl.envs.goal_space.CellGoalSpace`; ``k = grid // n``
    pixels per cell (at least 1), ``n`` the number of cells along the box's longer side.
    """
    size = float((space.cell_high[0] - space.cell_low[0])[0])  # cells are squares of this side
    span = space.high - space.low
    cells = torch.round(span / size).long()  # [2] cells along x and y
    k = max(1, int(grid) // int(cells.max()))
    nx, ny = (int(c) * k for c in cells)
    x_axis = space.low[0] + (torch.arange(nx, dtype=torch.float32) + 0.5) * (span[0] / nx)
    y_axis = space.low[1] + (torch.arange(ny, dtype=torch.float32) + 0.5) * (span[1] / ny)
    yy, xx = torch.meshgrid(y_axis, x_axis, indexing="ij")
    return x_axis, y_axis, torch.stack([xx, yy], dim=-1)


@torch.no_grad()
def ant_goal_maps(trainer, grid: int = ANT_MAX_GRID, max_grid: int = ANT_MAX_GRID) -> AntGoalMaps:
    """Compute the three Ant maps for the trainer's current policy, critic/ensemble and curriculum.

    ``grid`` is capped at ``max_grid`` per axis (the training default ``viz.grid=41`` would
    mean up to 1681 Ants): see the module docstring for the lattice and its cost.
    """
    env, keys = trainer.base_env, trainer.keys
    space = _ask(env, "goal_space")
    layout = np.asarray(_ask(env, "wall_layout"), dtype=bool)
    start = torch.as_tensor(_ask(env, "start_position"), dtype=torch.float32)
    x_axis, y_axis, goals = ant_lattice(space, min(int(grid), int(max_grid)))
    free = space.is_free(goals.reshape(-1, 2)).reshape(goals.shape[:2])  # [ny, nx]
    with preserved_rng(trainer):
        # s0: a fresh reset of the training env (the next collection resets it again anyway)
        observation = env.reset().get(keys.observation)
    observation = observation.reshape(-1, observation.shape[-1])[0]
    # the layout is centred on the origin (gymnasium-robotics' Maze), each cell a square of the cells' side
    size = float((space.cell_high[0] - space.cell_low[0])[0])
    half_w, half_h = layout.shape[1] * size / 2.0, layout.shape[0] * size / 2.0
    low, high = space.low.tolist(), space.high.tolist()
    return AntGoalMaps(
        env_id=getattr(env, "env_id", type(env).__name__),
        x_axis=x_axis.numpy(),
        y_axis=y_axis.numpy(),
        goals=goals.numpy(),
        **lattice_panels(trainer, free, goals[free], observation),
        start=start.numpy(),
        extent=(low[0], high[0], low[1], high[1]),
        layout=layout,
        wall_extent=(-half_w, half_w, -half_h, half_h),
    )

"""Goal spaces of the curricula: the box a teacher proposes in, mapped to and from env goals.

Box teachers (ALP-GMM, Covar-GMM, RIAC, GoalGAN) work in ``[0, 1]^d``; each env declares
the box of its own goal distribution and how a point of it becomes a valid goal:

* Fetch: the box the env samples targets from (gripper start + offset +- ``target_range``);
  dimensions the env keeps fixed (the table height of Push/Slide) are not part of the box;
* mazes (2-d and Ant): the maze's extent, a point inside a wall moved to the nearest free cell;
* Hand: the per-dimension range of the env's own goals (position and quaternion
  components; the quaternion part is renormalised). The env's goal parameters (offset,
  rotation angles) are not exposed by gymnasium-robotics, so this is the box they span.
"""

from __future__ import annotations

import torch


class BoxGoalSpace:
    """``[0, 1]^d`` <-> goals: an axis-aligned box over the goal dims the env varies.

    Args:
        low, high: ``[goal_dim]`` bounds of the env's goals; dims with ``high == low`` are
            fixed at ``low`` and not part of the teacher's box.
        quaternion: goal slice holding a unit quaternion (Hand manipulation: ``slice(3, 7)``),
            renormalised after the map.
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, quaternion: slice | None = None) -> None:
        self.low, self.high = low.float(), high.float()
        self.free = (self.high - self.low) > 1e-9  # [goal_dim] dims the box spans
        self.dim = int(self.free.sum())
        self.quaternion = quaternion
        if self.dim == 0:
            raise ValueError("goal box has no free dimension (low == high everywhere)")

    @property
    def goal_dim(self) -> int:
        return int(self.low.shape[0])

    def to_goals(self, points: torch.Tensor) -> torch.Tensor:
        """``[..., d]`` points of the unit box (clamped to it) -> ``[..., goal_dim]`` valid goals."""
        points = points.to(self.low.device, torch.float32).clamp(0.0, 1.0)
        goals = self.low.expand(*points.shape[:-1], self.goal_dim).clone()
        span = (self.high - self.low)[self.free]
        goals[..., self.free] = self.low[self.free] + points * span
        if self.quaternion is not None:
            q = goals[..., self.quaternion]
            goals[..., self.quaternion] = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return self.project(goals)

    def from_goals(self, goals: torch.Tensor) -> torch.Tensor:
        """``[..., goal_dim]`` goals -> ``[..., d]`` points of the unit box (clamped)."""
        goals = goals.to(self.low.device, torch.float32)
        span = (self.high - self.low)[self.free]
        return ((goals[..., self.free] - self.low[self.free]) / span).clamp(0.0, 1.0)

    def project(self, goals: torch.Tensor) -> torch.Tensor:
        """Make goals valid for the env (identity for a box)."""
        return goals

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim}, low={self.low.tolist()}, high={self.high.tolist()})"


class CellGoalSpace(BoxGoalSpace):
    """A box tiled by free cells: points outside every free cell go to the nearest point of one.

    Args:
        low, high: ``[2]`` extent of the free cells (the teacher's box).
        cell_low, cell_high: ``[F, 2]`` corners of each free cell, in goal coordinates.
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, cell_low: torch.Tensor, cell_high: torch.Tensor) -> None:
        super().__init__(low, high)
        self.cell_low, self.cell_high = cell_low.float(), cell_high.float()

    def is_free(self, points: torch.Tensor) -> torch.Tensor:
        """``[n]``: whether each of ``points [n, 2]`` lies in a free cell."""
        lo, hi = self.cell_low.to(points.device), self.cell_high.to(points.device)
        return ((points[:, None] >= lo[None]) & (points[:, None] <= hi[None])).all(-1).any(-1)

    def project(self, goals: torch.Tensor) -> torch.Tensor:
        flat = goals.reshape(-1, 2)
        lo, hi = self.cell_low.to(flat.device), self.cell_high.to(flat.device)
        inside = torch.maximum(torch.minimum(flat[:, None], hi[None]), lo[None])  # [n, F, 2] nearest point per cell
        nearest = (inside - flat[:, None]).pow(2).sum(-1).argmin(-1)  # [n]
        # a margin keeps projected goals strictly inside the cell (for the mazes, a border point is the wall's)
        margin = 1e-4
        chosen = inside[torch.arange(flat.shape[0], device=flat.device), nearest]
        chosen = torch.maximum(torch.minimum(chosen, hi[nearest] - margin), lo[nearest] + margin)
        return torch.where(self.is_free(flat)[:, None], flat, chosen).reshape(goals.shape)


class MazeGoalSpace(CellGoalSpace):
    """The maze's extent ``[-1, 1]^2``; points inside walls go to the nearest point of a free cell."""

    def __init__(self, family) -> None:
        from vds_torchrl.envs.maze import GRID_SIZE

        cells = family.free_cells.to(torch.float32)  # [F, 2] (row, col)
        # free cell c covers [c / G * 2 - 1, (c + 1) / G * 2 - 1] per axis, in the same (row, col) order as goals
        super().__init__(
            torch.full((2,), -1.0),
            torch.full((2,), 1.0),
            cells / GRID_SIZE * 2.0 - 1.0,
            (cells + 1.0) / GRID_SIZE * 2.0 - 1.0,
        )
        self.family = family

    def is_free(self, points: torch.Tensor) -> torch.Tensor:
        return self.family.is_free(points)  # the maze's own cell lookup: what its dynamics use

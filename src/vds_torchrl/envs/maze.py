"""The paper's 2-d point mazes A, B and C as one batched, pure-torch TorchRL env.

Geometry (SPEC section 4): a 13 x 13 grid over ``[-1, 1]^2``; cell ``(row, col)`` is
centred at ``((idx + 0.5) / 13) * 2 - 1``; ``x[0]`` follows the row, ``x[1]`` the column.
A position lies in cell ``clip(floor((x + 1) * 6.5), 0, 12)``. One env step is 10
sub-steps of ``0.01 * a``; the first sub-step that would enter a wall cancels the rest
of that step. The border rows/columns are all walls, so positions never leave the square.

Goal override contract (shared with the robotics envs): :meth:`MazeEnv._step` reads
``keys.desired_goal`` from its *input* tensordict and makes it the env's current goal,
so a curriculum transform that rewrites the goal after reset drives reward and success.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from vds_torchrl.envs.families import DistanceThresholdFamily
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

__all__ = [
    "GRID_SIZE",
    "MAZE_LAYOUTS",
    "N_SUBSTEPS",
    "SUBSTEP_SCALE",
    "MazeEnv",
    "MazeFamily",
    "cell_centre",
    "cell_index",
    "maze_dynamics",
    "parse_layout",
]

GRID_SIZE = 13
N_SUBSTEPS = 10
SUBSTEP_SCALE = 0.01
DISTANCE_THRESHOLD = 0.1

# Copied verbatim from SPEC section 4: '#' wall, '.' free, 'S' start (a free cell).
MAZE_LAYOUTS: dict[str, list[str]] = {
    "A": [
        "#############",
        "#S.#........#",
        "#..#........#",
        "#..#..####..#",
        "#.....#.....#",
        "#.....#.....#",
        "#..#..#..#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#..#..#..#",
        "#.....#.....#",
        "#.....#.....#",
        "#############",
    ],
    "B": [
        "#############",
        "#..........S#",
        "#...........#",
        "#..#######..#",
        "#........#..#",
        "#........#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#######..#",
        "#...........#",
        "#...........#",
        "#############",
    ],
    "C": [
        "#############",
        "#...........#",
        "#...........#",
        "#..#######..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#.....#..#",
        "#..#######..#",
        "#...........#",
        "#S..........#",
        "#############",
    ],
}


def parse_layout(rows: list[str]) -> tuple[torch.Tensor, tuple[int, int]]:
    """Parse a layout into a bool wall grid ``[13, 13]`` and the ``(row, col)`` of ``S``."""
    if len(rows) != GRID_SIZE or any(len(r) != GRID_SIZE for r in rows):
        raise ValueError(f"a maze layout must be {GRID_SIZE} strings of {GRID_SIZE} characters")
    unknown = set("".join(rows)) - set("#.S")
    if unknown:
        raise ValueError(f"unknown layout characters {sorted(unknown)}")
    starts = [(i, r.index("S")) for i, r in enumerate(rows) if "S" in r]
    if len(starts) != 1 or "".join(rows).count("S") != 1:
        raise ValueError("a maze layout needs exactly one 'S'")
    wall = torch.tensor([[c == "#" for c in r] for r in rows], dtype=torch.bool)
    return wall, starts[0]


def cell_centre(idx: torch.Tensor) -> torch.Tensor:
    """Continuous centre of integer cell indices (any shape), float32."""
    return ((idx.to(torch.float32) + 0.5) / GRID_SIZE) * 2.0 - 1.0


def cell_index(x: torch.Tensor) -> torch.Tensor:
    """Integer cell index of continuous coordinates (any shape), clipped to the grid."""
    return torch.floor((x + 1.0) * (GRID_SIZE / 2.0)).clamp_(0, GRID_SIZE - 1).to(torch.long)


def maze_dynamics(
    position: torch.Tensor,
    action: torch.Tensor,
    wall_flat: torch.Tensor,
    substep_k: torch.Tensor | None = None,
) -> torch.Tensor:
    """One env step for a batch: ``position [B, 2]``, ``action [B, 2]`` -> new position ``[B, 2]``.

    All 10 sub-steps are evaluated at once as ``p0 + k * 0.01 * a`` (k = 1..10); the new
    position is the candidate just before the first one that lands in a wall. Because the
    returned value is computed with exactly the same float ops as the checked candidate,
    it is guaranteed to be in a free cell.

    ``wall_flat`` is the wall grid flattened to ``[169]`` (bool) on the same device;
    ``substep_k`` optionally the precomputed float tensor ``[[1], ..., [10]]`` (shape ``[10, 1]``).
    """
    if substep_k is None:
        substep_k = torch.arange(1, N_SUBSTEPS + 1, dtype=position.dtype, device=position.device)[:, None]
    delta = action.clamp(-1.0, 1.0) * SUBSTEP_SCALE  # [B, 2]
    cand = position.unsqueeze(-2) + substep_k * delta.unsqueeze(-2)  # [B, 10, 2]
    idx = cell_index(cand)
    flat = idx[..., 0] * GRID_SIZE + idx[..., 1]  # [B, 10]
    free = ~wall_flat[flat]
    # number of leading free sub-steps: the rest of the step is cancelled after a wall hit
    n_ok = free.to(torch.int32).cumprod(-1).sum(-1, keepdim=True).to(position.dtype)  # [B, 1]
    return position + n_ok * delta


class MazeFamily(DistanceThresholdFamily):
    """Goal family of one maze: distance threshold 0.1 on 2-d positions plus a goal sampler.

    The sampler draws a free cell uniformly (so goals are uniform over the free area; in
    maze C that includes the enclosed, unreachable centre, as in the paper) and a uniform
    offset inside it.
    """

    def __init__(self, maze: str = "A") -> None:
        super().__init__(goal_dim=2, distance_threshold=DISTANCE_THRESHOLD)
        if maze not in MAZE_LAYOUTS:
            raise ValueError(f"unknown maze {maze!r}; choose from {sorted(MAZE_LAYOUTS)}")
        self.maze_name = maze
        self.layout, start_idx = parse_layout(MAZE_LAYOUTS[maze])
        self.start = cell_centre(torch.tensor(start_idx))
        self.free_cells = (~self.layout).nonzero()  # [F, 2] long, (row, col)

    @property
    def num_free_cells(self) -> int:
        """Number of free cells (A 100, B 99, C 97)."""
        return int(self.free_cells.shape[0])

    def sample_goals(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``n`` goals uniform over the free area, float32 ``[n, 2]`` on the generator's device (CPU by default)."""
        device = generator.device if generator is not None else torch.device("cpu")
        cells = self.free_cells.to(device)
        pick = torch.randint(cells.shape[0], (n,), generator=generator, device=device)
        offset = torch.rand((n, 2), generator=generator, device=device)
        return ((cells[pick].to(torch.float32) + offset) / GRID_SIZE) * 2.0 - 1.0

    def is_free(self, x: torch.Tensor) -> torch.Tensor:
        """Whether positions ``[..., 2]`` lie in a free cell (shape ``[...]``)."""
        idx = cell_index(x)
        return ~self.layout.to(x.device)[idx[..., 0], idx[..., 1]]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(maze={self.maze_name!r}, distance_threshold={self.distance_threshold})"


class MazeEnv(EnvBase):
    """Batched 2-d point maze (A, B or C of the paper), pure torch, ``batch_size=[num_envs]``.

    Observation = achieved goal = position (2-d); the goal is resampled uniformly over the
    free area at each reset. Reward ``-(||x - g|| > 0.1)``, ``is_success = ||x - g|| < 0.1``.
    Never terminates; truncated (and done) once an env has made ``max_episode_steps`` steps.

    The current goal of each env is whatever ``keys.desired_goal`` the input tensordict of
    :meth:`step` carries (falling back to the goal drawn at reset when absent); this is the
    hook through which curriculum transforms set goals.
    """

    max_action: float = 1.0

    def __init__(
        self,
        maze: str = "A",
        num_envs: int = 2,
        max_episode_steps: int = 50,
        device: torch.device | str | None = "cpu",
        keys: GoalKeys = DEFAULT_KEYS,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.family = MazeFamily(maze)
        self.maze_name = maze
        self.keys = keys
        self.num_envs = num_envs
        self.max_episode_steps = int(max_episode_steps)
        dev = self.device
        self.layout = self.family.layout.to(dev)
        self.start = self.family.start.to(dev)
        # hot-path constants, precomputed once
        self._wall_flat = self.layout.reshape(-1).contiguous()
        self._substep_k = torch.arange(1, N_SUBSTEPS + 1, dtype=torch.float32, device=dev)[:, None]
        # goals are drawn on CPU so a seed gives the same goals on every device
        self._generator = torch.Generator()
        self._generator.manual_seed(int(torch.randint(0, 2**62, (1,)).item()))

        self._position = self.start.expand(num_envs, 2).clone()
        self._goal = torch.zeros(num_envs, 2, device=dev)
        self._steps = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.observation_dim = self.goal_dim = self.action_dim = 2
        # candidate goals for curricula come from their own stream, so proposing never shifts the env's goals
        self._candidate_generator = torch.Generator()
        self._candidate_generator.manual_seed(int(torch.randint(0, 2**62, (1,)).item()))
        self._make_specs()

    def rng_state(self) -> dict:
        """Random streams (for exact resume at an episode boundary)."""
        return {"goals": self._generator.get_state(), "candidates": self._candidate_generator.get_state()}

    def set_rng_state(self, state: dict) -> None:
        self._generator.set_state(state["goals"])
        self._candidate_generator.set_state(state["candidates"])

    def goal_space(self):
        """The maze's extent for the box curricula; points in walls move to the nearest free cell."""
        from vds_torchrl.envs.goal_space import MazeGoalSpace

        return MazeGoalSpace(self.family)

    def sample_goal_candidates(self, n: int) -> torch.Tensor:
        """``[num_envs, n, 2]`` goals from the env's own goal distribution (for curricula)."""
        goals = self.family.sample_goals(self.num_envs * n, generator=self._candidate_generator)
        return goals.view(self.num_envs, n, 2).to(self.device)

    def _make_specs(self) -> None:
        k, b, dev = self.keys, self.batch_size, self.device
        obs = Composite(shape=b, device=dev)
        for key in (k.observation, k.achieved_goal, k.desired_goal):
            obs[key] = Bounded(-1.0, 1.0, shape=(*b, 2), dtype=torch.float32, device=dev)
        obs[k.is_success] = Unbounded(shape=(*b, 1), dtype=torch.bool, device=dev)
        self.observation_spec = obs
        act = Composite(shape=b, device=dev)
        act[k.action] = Bounded(-self.max_action, self.max_action, shape=(*b, 2), dtype=torch.float32, device=dev)
        self.full_action_spec = act
        rew = Composite(shape=b, device=dev)
        rew[k.reward] = Unbounded(shape=(*b, 1), dtype=torch.float32, device=dev)
        self.full_reward_spec = rew
        done = Composite(shape=b, device=dev)
        for key in (k.done, k.terminated, k.truncated):
            done[key] = Unbounded(shape=(*b, 1), dtype=torch.bool, device=dev)
        self.full_done_spec = done

    # ------------------------------------------------------------------ torchrl API
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self._generator.seed()
            self._candidate_generator.seed()
        else:
            self._generator.manual_seed(int(seed))
            self._candidate_generator.manual_seed(int(seed) + 7_919)

    def _observation(self, reward: bool) -> dict:
        """Output entries for the current state (shared by reset and step)."""
        k = self.keys
        pos, goal = self._position, self._goal
        # clones: consumers may edit outputs in place, which must not touch the env state
        out = {
            k.observation: pos.clone(),
            k.achieved_goal: pos.clone(),
            k.desired_goal: goal.clone(),
            k.is_success: self.family.success(pos, goal).unsqueeze(-1),
        }
        if reward:
            out[k.reward] = self.family.reward(pos, goal).unsqueeze(-1)
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        if mask is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        else:
            mask = mask.reshape(self.num_envs).to(self.device)
        n = int(mask.sum())
        # fresh tensors (no in-place writes) so earlier outputs handed out stay intact
        new_goal = self.family.sample_goals(n, self._generator).to(self.device)
        goal = self._goal.clone()
        goal[mask] = new_goal
        self._goal = goal
        self._position = torch.where(mask[:, None], self.start, self._position)
        self._steps = torch.where(mask, 0, self._steps)

        out = self._observation(reward=False)
        false = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        k = self.keys
        out[k.done] = false
        out[k.terminated] = false
        out[k.truncated] = false
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.keys
        goal = tensordict.get(k.desired_goal, None)
        if goal is not None:
            # the goal override contract: the tensordict's goal is the env's goal
            self._goal = goal.to(device=self.device, dtype=torch.float32)
        action = tensordict.get(k.action).to(self.device, torch.float32)
        new_pos = maze_dynamics(self._position, action, self._wall_flat, self._substep_k)
        steps = self._steps + 1
        partial = tensordict.get("_step", None)
        if partial is not None:
            # torchrl partial steps: envs outside the mask keep their state
            partial = partial.reshape(self.num_envs).to(self.device)
            new_pos = torch.where(partial[:, None], new_pos, self._position)
            steps = torch.where(partial, steps, self._steps)
        self._position = new_pos
        self._steps = steps

        out = self._observation(reward=True)
        truncated = (steps >= self.max_episode_steps).unsqueeze(-1)
        out[k.done] = truncated
        out[k.terminated] = torch.zeros_like(truncated)
        out[k.truncated] = truncated
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ helpers
    @property
    def position(self) -> torch.Tensor:
        """Current positions ``[num_envs, 2]`` (read-only view of the state)."""
        return self._position

    @property
    def goal(self) -> torch.Tensor:
        """Current goals ``[num_envs, 2]``."""
        return self._goal

    def set_positions(self, position: torch.Tensor, goal: torch.Tensor | None = None) -> None:
        """Place the envs at ``position [num_envs, 2]`` (and optionally set goals); for tests and tools."""
        position = position.to(self.device, torch.float32).reshape(self.num_envs, 2).clone()
        if not bool(self.family.is_free(position).all()):
            raise ValueError("set_positions: every position must lie in a free cell")
        self._position = position
        if goal is not None:
            self._goal = goal.to(self.device, torch.float32).reshape(self.num_envs, 2).clone()

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(maze={self.maze_name!r}, num_envs={self.num_envs}, "
            f"max_episode_steps={self.max_episode_steps}, device={self.device})"
        )

"""Goal-space figures of a run (the paper's Figure 4, "Does VDS sample meaningful goals?").

For the 2-d mazes, one PNG per call with three panels over a ``grid x grid`` lattice of
goals covering ``[-1, 1]^2`` (pixel centres; goals inside wall cells are masked):

(i)   success of the current deterministic policy per goal: every grid goal gets its own
      env of one fresh batched :class:`~vds_torchrl.envs.maze.MazeEnv`, whose goal is set
      through the goal-override contract, and the success of the last of ``T`` steps is
      shown (the same definition as ``eval/success_rate``);
(ii)  ``Q(s0, pi(s0, g), g)`` at the start state: the mean over the VDS value ensemble when
      the curriculum has one, otherwise the agent's critic;
(iii) the goal distribution of the curriculum restricted to the grid goals,
      ``p = f(std) / sum f(std)`` with the curriculum's own ``f`` (uniform for
      ``curriculum=uniform``), with the last 50 training goals as red dots.

For the Fetch tasks (3-d goals) the figure is a top-down ``(x, y)`` projection: candidate
goals drawn by the training env's own ``sample_goal_candidates`` at a fresh reset state,
coloured by ``Q`` and by ``p``, plus the last training goals. Hand tasks have no figure.

Rendering never changes the course of training: every random stream it touches (torch,
numpy, python, the training env's goal streams) is restored afterwards, so a run with
``viz.every`` on gives the same metrics as one without.

Command line (a run folder or a checkpoint file)::

    python -m vds_torchrl.viz.heatmaps outputs/.../run [--out DIR] [--grid 41] [--device cpu]
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from vds_torchrl.trainers.checkpoint import rng_state, set_rng_state
from vds_torchrl.trainers.evaluate import load_trainer

__all__ = [
    "FIGURE_NAME",
    "FetchGoalMaps",
    "MazeGoalMaps",
    "fetch_goal_maps",
    "goal_distribution",
    "goal_values",
    "grid_goals",
    "main",
    "maze_goal_maps",
    "plot_fetch_maps",
    "plot_maze_maps",
    "policy_success",
    "recent_training_goals",
    "render_goal_figures",
]

log = logging.getLogger(__name__)

FIGURE_NAME = "goal_space_epoch{epoch:04d}.png"
RECENT_GOALS = 50  # the paper's "most recent 50 training goals"
WALL_COLOR = "#3b3b3b"
# free area without a grid sample (a pixel whose centre is in a wall but which overlaps a free cell)
UNSAMPLED_COLOR = "#e0e0e0"
LEGEND = dict(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7.5, frameon=False)
DPI = 130


# ---------------------------------------------------------------------------- data
@dataclass
class MazeGoalMaps:
    """The three maze maps on a ``grid x grid`` lattice; entry ``[i, j]`` is goal ``(axis[i], axis[j])``.

    ``x[0]`` (the maze row) runs along the first array axis, ``x[1]`` (the column) along the
    second, so the arrays read like the layout drawings of SPEC section 4. ``success``, ``q``
    and ``probability`` are NaN at goals inside walls; ``probability`` sums to 1 over the rest.
    """

    maze: str
    axis: np.ndarray  # [grid] goal coordinate of each row/column of the maps
    goals: np.ndarray  # [grid, grid, 2]
    free: np.ndarray  # [grid, grid] bool: goal lies in a free cell
    success: np.ndarray  # [grid, grid] 0/1 last-step success of the deterministic policy
    q: np.ndarray  # [grid, grid] Q(s0, pi(s0, g), g): ensemble mean or critic
    probability: np.ndarray  # [grid, grid] goal distribution over the free grid goals
    std: np.ndarray | None  # [grid, grid] ensemble std (None without an ensemble)
    q_label: str
    distribution_label: str
    recent_goals: np.ndarray  # [n <= 50, 2] last training goals, oldest first
    start: np.ndarray  # [2] the start position s0
    layout: np.ndarray  # [13, 13] bool walls


@dataclass
class FetchGoalMaps:
    """Candidate goals of a Fetch task at one reset state, with their ``Q`` and probability."""

    env_id: str
    candidates: np.ndarray  # [N, 3]
    q: np.ndarray  # [N]
    probability: np.ndarray  # [N], sums to 1
    std: np.ndarray | None  # [N] ensemble std (None without an ensemble)
    q_label: str
    distribution_label: str
    recent_goals: np.ndarray  # [n <= 50, 3]
    start: np.ndarray  # [3] achieved goal at the reset state (gripper or object)


# ---------------------------------------------------------------------------- pieces
def grid_goals(grid: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(axis [grid], goals [grid, grid, 2])``: pixel centres of a ``grid x grid`` tiling of ``[-1, 1]^2``.

    Pixel centres rather than ``linspace(-1, 1)``: the image then covers exactly the maze
    square and no sample sits on the (always walled) border line.
    """
    if grid < 2:
        raise ValueError(f"grid must be >= 2, got {grid}")
    axis = -1.0 + (torch.arange(grid, dtype=torch.float32) + 0.5) * (2.0 / grid)
    goals = torch.stack(torch.meshgrid(axis, axis, indexing="ij"), dim=-1)
    return axis, goals


def _ensemble(trainer):
    return getattr(trainer.curriculum, "ensemble", None)


@torch.no_grad()
def goal_values(
    trainer, observation: torch.Tensor, goals: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor | None, str]:
    """``(q [G], std [G] or None, label)`` of ``Q(s0, pi(s0, g), g)`` for one state ``observation [obs_dim]``.

    With a value ensemble (VDS): mean and population std over the members, computed by the
    same :func:`~vds_torchrl.curriculum.vds.value_disagreement` the curriculum samples with.
    Without one: the agent's critic, and no std.
    """
    keys, policy = trainer.keys, trainer.agent.policy
    goals = goals.to(trainer.device)
    observation = observation.to(trainer.device)
    ensemble = _ensemble(trainer)
    if ensemble is not None:
        from vds_torchrl.curriculum.vds import value_disagreement

        std, q = value_disagreement(ensemble, policy, observation[None], goals[None], keys)
        return q[0], std[0], f"mean Q over the {ensemble.num_members} ensemble members"
    obs = observation.expand(goals.shape[0], observation.shape[-1])
    td = TensorDict({keys.observation: obs, keys.desired_goal: goals}, batch_size=goals.shape[:1], device=goals.device)
    trainer.agent.critic(policy(td))  # the policy also writes the normalised input the critic reads
    return td.get(keys.state_action_value).squeeze(-1), None, "critic Q (no value ensemble)"


def goal_distribution(trainer, std: torch.Tensor | None, n: int, device=None) -> tuple[torch.Tensor, str]:
    """``(p [n], label)``: the curriculum's sampling distribution restricted to ``n`` given goals.

    VDS: ``f(std) / sum f(std)`` with the curriculum's ``f`` (and its uniform fallback when
    all weights vanish); any curriculum without an ensemble samples the env's own uniform goals.
    """
    f = getattr(getattr(trainer.curriculum, "transform", None), "f", None)
    if std is not None and f is not None:
        from vds_torchrl.curriculum.vds import goal_probabilities

        name = getattr(trainer.curriculum.transform, "disagreement", "f")
        return goal_probabilities(std, f), f"VDS: p ∝ f(std), f = {name}"
    return torch.full((n,), 1.0 / n, device=device), f"{trainer.curriculum.name}: uniform goals"


def recent_training_goals(trainer, n: int = RECENT_GOALS) -> torch.Tensor:
    """The last ``n`` training goals ``[<= n, goal_dim]``, oldest first (on CPU).

    The VDS curriculum keeps the goals it chose; for other curricula they are the goals of
    the last ``n`` episodes written to the replay buffer (its ring order).
    """
    recent = getattr(trainer.curriculum, "recent_goals", None)
    if recent is not None:
        return recent[-n:].detach().cpu()
    replay = trainer.replay
    size = len(replay)
    goal_dim = getattr(trainer.base_env, "goal_dim", 0)
    if size == 0:
        return torch.zeros(0, goal_dim)
    m = min(n, size)
    capacity = replay._storage.max_size
    rows = (replay.write_count - m + torch.arange(m)) % capacity
    episodes = replay._storage.get(rows)  # [m, T + 1]: the goal is constant within an episode
    return episodes.get(trainer.keys.desired_goal)[:, 0].detach().cpu()


@torch.no_grad()
def policy_success(trainer, goals: torch.Tensor) -> torch.Tensor:
    """Last-step success ``[G]`` (bool) of ``trainer.agent.policy`` from the start state towards each maze goal.

    One fresh :class:`MazeEnv` with one env per goal rolls all goals out together for
    ``trainer.T`` steps; the goals enter through the goal-override contract (the env reads
    ``desired_goal`` from each step's input tensordict), exactly as curriculum goals do.
    """
    from vds_torchrl.envs.maze import MazeEnv

    env = MazeEnv(
        trainer.base_env.maze_name,
        num_envs=goals.shape[0],
        max_episode_steps=trainer.T,
        device=trainer.device,
        keys=trainer.keys,
    )
    td = env.reset()
    td.set(trainer.keys.desired_goal, goals.to(env.device, torch.float32))
    rollout = env.rollout(trainer.T, trainer.agent.policy, tensordict=td, auto_reset=False, break_when_any_done=False)
    return rollout.get(("next", trainer.keys.is_success))[:, -1].reshape(-1)


@contextlib.contextmanager
def preserved_rng(trainer) -> Iterator[None]:
    """Restore every random stream rendering may touch (global RNGs, the training env's streams).

    Building a fresh maze env draws its seeds from torch's global RNG and the Fetch figure
    resets the training env; without this, switching ``viz.every`` on would change the run.
    """
    global_state = rng_state()
    cuda_state = torch.cuda.get_rng_state_all() if torch.cuda.is_available() and torch.cuda.is_initialized() else None
    env = trainer.base_env
    env_state = env.rng_state() if hasattr(env, "rng_state") else None
    try:
        yield
    finally:
        set_rng_state(global_state)
        if cuda_state is not None:
            torch.cuda.set_rng_state_all(cuda_state)
        if env_state is not None:
            env.set_rng_state(env_state)


# ---------------------------------------------------------------------------- maps
@torch.no_grad()
def maze_goal_maps(trainer, grid: int = 41) -> MazeGoalMaps:
    """Compute the three maze maps for the trainer's current policy, critic/ensemble and curriculum."""
    family = trainer.base_env.family
    axis, goals = grid_goals(grid)
    free = family.is_free(goals)  # [grid, grid]
    free_goals = goals[free]  # [G, 2]: only free goals are rolled out and scored
    with preserved_rng(trainer):
        success = policy_success(trainer, free_goals)
    start = family.start.to(torch.float32)  # observation = position, so s0 is the start position
    q, std, q_label = goal_values(trainer, start, free_goals)
    p, p_label = goal_distribution(trainer, std, free_goals.shape[0], device=q.device)

    def scatter(values: torch.Tensor) -> np.ndarray:
        out = np.full((grid, grid), np.nan, dtype=np.float64)
        out[free.numpy()] = values.detach().double().cpu().numpy()
        return out

    return MazeGoalMaps(
        maze=family.maze_name,
        axis=axis.numpy(),
        goals=goals.numpy(),
        free=free.numpy(),
        success=scatter(success.float()),
        q=scatter(q),
        probability=scatter(p),
        std=None if std is None else scatter(std),
        q_label=q_label,
        distribution_label=p_label,
        recent_goals=recent_training_goals(trainer).numpy(),
        start=start.numpy(),
        layout=family.layout.numpy(),
    )


def is_fetch(env) -> bool:
    """A gymnasium-robotics Fetch env (3-d goals drawn around the gripper's initial position)."""
    sims = getattr(env, "simulators", None)
    return bool(sims) and hasattr(sims[0], "initial_gripper_xpos") and getattr(env, "goal_dim", None) == 3


@torch.no_grad()
def fetch_goal_maps(trainer, n: int = 1681) -> FetchGoalMaps:
    """``n`` candidate goals of the first training env at a fresh reset state, with ``Q`` and ``p``.

    The candidates come from ``trainer.base_env.sample_goal_candidates``, the sampler VDS
    proposes from, so ``p`` is the distribution the next proposal would draw from
    (normalised over these ``n`` instead of ``curriculum.n_candidates`` candidates).
    """
    env, keys = trainer.base_env, trainer.keys
    with preserved_rng(trainer):
        # a reset state, as at a proposal; the next collection resets the env again anyway
        td = env.reset()
        candidates = env.sample_goal_candidates(n)[0]  # [n, 3]
    observation = td.get(keys.observation)[0]
    q, std, q_label = goal_values(trainer, observation, candidates)
    p, p_label = goal_distribution(trainer, std, n, device=q.device)
    return FetchGoalMaps(
        env_id=getattr(env, "env_id", type(env).__name__),
        candidates=candidates.cpu().numpy(),
        q=q.double().cpu().numpy(),
        probability=p.double().cpu().numpy(),
        std=None if std is None else std.double().cpu().numpy(),
        q_label=q_label,
        distribution_label=p_label,
        recent_goals=recent_training_goals(trainer).numpy(),
        start=td.get(keys.achieved_goal)[0].cpu().numpy(),
    )


# ---------------------------------------------------------------------------- drawing
def _figure(width: float, height: float):
    """A matplotlib Figure on the Agg canvas, without pyplot.

    pyplot (and ``matplotlib.use``) would switch the process-wide backend, which a figure
    drawn in the middle of training (maybe in a notebook) must not do.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _cmap(name: str):
    import matplotlib

    # masked (wall) goals are transparent: the axes background shows through, and the walls are drawn on top
    return matplotlib.colormaps[name].with_extremes(bad=(0.0, 0.0, 0.0, 0.0))


def _p_max(p: np.ndarray) -> float:
    """Top of the probability colour scale: at least twice the uniform value.

    A uniform (or nearly uniform) distribution then shows as a flat mid tone rather than
    the darkest colour, so "no preference" and "strong preference" look different.
    """
    n = int(np.isfinite(p).sum())
    return max(float(np.nanmax(p)), 2.0 / max(n, 1))


def _maze_panel(
    fig,
    ax,
    maps: MazeGoalMaps,
    values: np.ndarray,
    cmap: str,
    title: str,
    vmin=None,
    vmax=None,
    dots: bool = False,
    cbar_label: str = "",
) -> None:
    from matplotlib.colors import to_rgba

    extent = (-1.0, 1.0, 1.0, -1.0)  # columns (x[1]) left to right, rows (x[0]) top to bottom
    ax.set_facecolor(UNSAMPLED_COLOR)
    im = ax.imshow(
        np.ma.masked_invalid(values),
        cmap=_cmap(cmap),
        vmin=vmin,
        vmax=vmax,
        extent=extent,
        interpolation="nearest",
        origin="upper",
    )
    # walls at the maze's own 13 x 13 resolution on top, so their edges are exact whatever the grid
    walls = np.zeros((*maps.layout.shape, 4))
    walls[maps.layout] = to_rgba(WALL_COLOR)
    ax.imshow(walls, extent=extent, interpolation="nearest", origin="upper")
    # the maze is drawn with x[0] (row) downwards and x[1] (column) to the right
    _draw_goal_markers(ax, maps.recent_goals[:, [1, 0]] if dots else None, (maps.start[1], maps.start[0]), "start")
    ax.set_xlim(-1, 1)
    ax.set_ylim(1, -1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9.5)
    ax.set_xlabel("goal x[1] (maze column)", fontsize=8)
    ax.set_ylabel("goal x[0] (maze row)", fontsize=8)
    ax.tick_params(labelsize=7)
    cbar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    cbar.ax.tick_params(labelsize=7)
    if cbar_label:
        cbar.set_label(cbar_label, fontsize=8)


def plot_maze_maps(maps: MazeGoalMaps, path: Path, title: str = "") -> Path:
    """Draw the three maze panels into one PNG at ``path``."""
    fig = _figure(15.0, 4.9)
    axes = fig.subplots(1, 3)
    success_rate = float(np.nanmean(maps.success))
    _maze_panel(
        fig,
        axes[0],
        maps,
        maps.success,
        "Greens",
        f"(i) success of the policy per goal (mean {success_rate:.2f})",
        vmin=0.0,
        vmax=1.0,
        cbar_label="last-step success",
    )
    _maze_panel(fig, axes[1], maps, maps.q, "viridis", f"(ii) {maps.q_label}", cbar_label="Q(s0, π(s0, g), g)")
    _maze_panel(
        fig,
        axes[2],
        maps,
        maps.probability,
        "Blues",
        f"(iii) {maps.distribution_label}",
        vmin=0.0,
        vmax=_p_max(maps.probability),
        dots=True,
        cbar_label="p(g) over the grid goals (sums to 1)",
    )
    axes[2].legend(**LEGEND)
    return _save(fig, path, title)


def plot_fetch_maps(maps: FetchGoalMaps, path: Path, title: str = "") -> Path:
    """Draw the top-down (x, y) view of the candidates coloured by ``Q`` and by ``p`` into one PNG."""
    fig = _figure(11.0, 4.9)
    axes = fig.subplots(1, 2)
    xy = maps.candidates[:, :2]
    for ax, values, cmap, panel, label in (
        (axes[0], maps.q, "viridis", f"(ii) {maps.q_label}", "Q(s0, π(s0, g), g)"),
        (axes[1], maps.probability, "Blues", f"(iii) {maps.distribution_label}", "p(g) over the candidates"),
    ):
        order = np.argsort(values, kind="stable")  # highest values drawn last, on top
        is_p = values is maps.probability
        sc = ax.scatter(
            xy[order, 0],
            xy[order, 1],
            c=values[order],
            cmap=cmap,
            s=14,
            edgecolors="none",
            vmin=0.0 if is_p else None,
            vmax=_p_max(values) if is_p else None,
        )
        recent = maps.recent_goals[:, :2] if ax is axes[1] else None
        _draw_goal_markers(ax, recent, (maps.start[0], maps.start[1]), "achieved goal at s0")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(panel, fontsize=9.5)
        ax.set_xlabel("goal x (m, table plane)", fontsize=8)
        ax.set_ylabel("goal y (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.25)
        cbar = fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.03)
        cbar.ax.tick_params(labelsize=7)
        cbar.set_label(label, fontsize=8)
    axes[1].legend(**LEGEND)
    return _save(fig, path, title)


# ---------------------------------------------------------------------------- entry points
def render_goal_figures(trainer, out_dir: str | Path, epoch: int, grid: int = 41) -> list[Path]:
    """Write the goal-space figure of the trainer's current state; returns the PNGs written.

    Mazes: the three panels of :func:`plot_maze_maps` on a ``grid x grid`` lattice. Fetch:
    the top-down view of :func:`plot_fetch_maps` with ``grid ** 2`` candidates. Other
    tasks (Hand: goals are poses, no meaningful 2-d view): nothing, ``[]``.
    The file is ``out_dir / goal_space_epoch{epoch:04d}.png``.
    """
    from vds_torchrl.envs.maze import MazeEnv

    env, cfg = trainer.base_env, trainer.cfg
    path = Path(out_dir) / FIGURE_NAME.format(epoch=epoch)
    title = f"{cfg.env.name} · curriculum {trainer.curriculum.name} · epoch {epoch} · {trainer.env_steps:,} env steps"
    if isinstance(env, MazeEnv):
        return [plot_maze_maps(maze_goal_maps(trainer, grid), path, title)]
    if is_fetch(env):
        return [plot_fetch_maps(fetch_goal_maps(trainer, grid * grid), path, f"{title} · top-down (x, y)")]
    log.debug("no goal-space figure for %s (only mazes and Fetch tasks have one)", cfg.env.id)
    return []


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m vds_torchrl.viz.heatmaps",
        description="Goal-space figures (success, Q and goal distribution per goal) from a run's checkpoint.",
    )
    p.add_argument("target", type=Path, help="run folder (holding checkpoint.pt) or a checkpoint file")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <run>/figures)")
    p.add_argument("--grid", type=int, default=None, help="grid points per axis (default: the run's viz.grid, else 41)")
    p.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    return p


def _save(fig, path: Path, title: str) -> Path:
    """Title, lay out and write a figure as PNG (creating its folder)."""
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _draw_goal_markers(ax, recent_xy, start_xy, start_label: str) -> None:
    """Recent training goals as red dots (when given) and the start as a gold star."""
    if recent_xy is not None and len(recent_xy):
        ax.scatter(
            recent_xy[:, 0],
            recent_xy[:, 1],
            s=16,
            c="red",
            edgecolors="white",
            linewidths=0.5,
            zorder=3,
            label=f"last {len(recent_xy)} training goals",
        )
    ax.scatter(
        [start_xy[0]],
        [start_xy[1]],
        s=170,
        marker="*",
        c="gold",
        edgecolors="black",
        linewidths=0.8,
        zorder=4,
        label=start_label,
    )


def main(argv: list[str] | None = None) -> int:
    """Render the goal-space figure of a checkpoint; returns the exit status (1: cannot load, 2: no figure)."""
    from vds_torchrl.trainers.checkpoint import CheckpointError, resolve_checkpoint

    args = build_parser().parse_args(argv)
    try:
        ckpt = resolve_checkpoint(args.target)
    except CheckpointError as err:
        print(f"heatmaps: {err}", file=sys.stderr)
        return 1
    out_dir = args.out or ckpt.parent / "figures"
    with tempfile.TemporaryDirectory(prefix="vds_heatmaps_") as scratch:
        try:
            trainer = load_trainer(ckpt, scratch, args.device)
        except (CheckpointError, ValueError) as err:  # ValueError: ConfigError of the rebuilt trainer
            print(f"heatmaps: {err}", file=sys.stderr)
            return 1
        grid = args.grid or int(trainer.cfg.get("viz", {}).get("grid", 41))
        paths = render_goal_figures(trainer, out_dir, trainer.epoch, grid=grid)
    if not paths:
        print(f"heatmaps: no goal-space figure for {trainer.cfg.env.id} (only mazes and Fetch tasks)", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

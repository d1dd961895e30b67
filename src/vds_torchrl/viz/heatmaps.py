"""Goal-space figures of a run (the paper's Figure 4, "Does VDS sample meaningful goals?").

For the 2-d mazes, one PNG per call with three panels over a ``grid x grid`` lattice of goals
(success of the current policy, ``Q(s0, pi(s0, g), g)`` and the curriculum's goal distribution,
each defined in :mod:`vds_torchrl.viz.goal_maps`, which computes them); for the Ant mazes
(``env=ant_umaze``, ``env=ant_open``) the same three panels as a top-down ``(x, y)`` view of the
maze in metres, on a coarser lattice (at most 15 goals per axis: each is one Ant rolled out for
``T`` steps; :mod:`vds_torchrl.viz.ant_goal_maps`); for the Fetch tasks a top-down ``(x, y)``
view of scored candidate goals. Hand tasks have no figure. Rendering
restores every random stream it touches, so a run with ``viz.every`` on gives the same metrics
as one without.

Command line (a run folder or a checkpoint file)::

    python -m vds_torchrl.viz.heatmaps outputs/.../run [--out DIR] [--grid 41] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from pathlib import Path

import numpy as np

from vds_torchrl.trainers.evaluate import load_trainer
from vds_torchrl.viz.ant_goal_maps import AntGoalMaps, ant_goal_maps, is_ant_maze
from vds_torchrl.viz.goal_maps import (
    FetchGoalMaps,
    MazeGoalMaps,
    fetch_goal_maps,
    frontier_report,
    goal_distribution,
    goal_values,
    grid_goals,
    is_fetch,
    maze_goal_maps,
    policy_success,
    recent_training_goals,
)

__all__ = [
    "FIGURE_NAME",
    "AntGoalMaps",
    "FetchGoalMaps",
    "MazeGoalMaps",
    "ant_goal_maps",
    "fetch_goal_maps",
    "goal_distribution",
    "goal_values",
    "grid_goals",
    "load_trainer",
    "main",
    "maze_goal_maps",
    "plot_ant_maps",
    "plot_fetch_maps",
    "plot_maze_maps",
    "policy_success",
    "recent_training_goals",
    "render_goal_figures",
]

log = logging.getLogger(__name__)

FIGURE_NAME = "goal_space_epoch{epoch:04d}.png"
WALL_COLOR = "#3b3b3b"
# free area without a grid sample (a pixel whose centre is in a wall but which overlaps a free cell)
UNSAMPLED_COLOR = "#e0e0e0"
LEGEND = dict(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7.5, frameon=False)
DPI = 130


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
    _label_panel(fig, ax, im, title, "goal x[1] (maze column)", "goal x[0] (maze row)", cbar_label)


def _label_panel(fig, ax, mappable, title: str, xlabel: str, ylabel: str, cbar_label: str) -> None:
    """Title, axis labels and colour bar of one goal-map panel, in the fonts every panel here uses."""
    ax.set_title(title, fontsize=9.5)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    cbar = fig.colorbar(mappable, ax=ax, fraction=0.046, pad=0.03)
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


def _ant_panel(fig, ax, maps: AntGoalMaps, values: np.ndarray, cmap: str, title: str, cbar_label: str, **kw) -> None:
    """One top-down Ant maze panel: ``x`` to the right, ``y`` up, walls at the cell resolution on top."""
    from matplotlib.colors import to_rgba

    dots = kw.pop("dots", False)
    ax.set_facecolor(UNSAMPLED_COLOR)
    im = ax.imshow(
        np.ma.masked_invalid(values),
        cmap=_cmap(cmap),
        extent=maps.extent,
        interpolation="nearest",
        origin="lower",  # row i of the maps is y_axis[i], growing upwards
        **kw,
    )
    walls = np.zeros((*maps.layout.shape, 4))
    walls[maps.layout] = to_rgba(WALL_COLOR)
    ax.imshow(walls, extent=maps.wall_extent, interpolation="nearest", origin="upper")  # layout row 0: largest y
    _draw_goal_markers(ax, maps.recent_goals if dots else None, maps.start, "start (reset noise +-1 m)")
    left, right, bottom, top = maps.wall_extent
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    ax.set_aspect("equal")
    _label_panel(fig, ax, im, title, "goal x (m)", "goal y (m)", cbar_label)


def plot_ant_maps(maps: AntGoalMaps, path: Path, title: str = "") -> Path:
    """Draw the three top-down Ant maze panels into one PNG at ``path``."""
    fig = _figure(15.0, 4.9)
    axes = fig.subplots(1, 3)
    ny, nx = maps.free.shape
    success_rate = float(np.nanmean(maps.success))
    _ant_panel(
        fig,
        axes[0],
        maps,
        maps.success,
        "Greens",
        f"(i) success per goal, {nx} x {ny} goals (mean {success_rate:.2f})",
        "last-step success",
        vmin=0.0,
        vmax=1.0,
    )
    _ant_panel(fig, axes[1], maps, maps.q, "viridis", f"(ii) {maps.q_label}", "Q(s0, π(s0, g), g)")
    _ant_panel(
        fig,
        axes[2],
        maps,
        maps.probability,
        "Blues",
        f"(iii) {maps.distribution_label}",
        "p(g) over the lattice goals (sums to 1)",
        vmin=0.0,
        vmax=_p_max(maps.probability),
        dots=True,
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
        ax.grid(alpha=0.25)
        _label_panel(fig, ax, sc, panel, "goal x (m, table plane)", "goal y (m)", label)
    axes[1].legend(**LEGEND)
    return _save(fig, path, title)


# ---------------------------------------------------------------------------- entry points
def render_goal_figures(trainer, out_dir: str | Path, epoch: int, grid: int = 41, frontier: bool = False) -> list[Path]:
    """Write the goal-space figure of the trainer's current state; returns the files written.

    Mazes: the three panels of :func:`plot_maze_maps` on a ``grid x grid`` lattice. Ant
    mazes: the three top-down panels of :func:`plot_ant_maps`, at most ``min(grid, 15)`` goals
    per axis (:func:`ant_goal_maps`). Fetch: the top-down view of :func:`plot_fetch_maps` with
    ``grid ** 2`` candidates. Other
    tasks (Hand: goals are poses, no meaningful 2-d view): nothing, ``[]``.
    The file is ``out_dir / goal_space_epoch{epoch:04d}.png``; with ``frontier`` (mazes) also
    ``frontier_epoch{epoch:04d}.json``, :func:`~vds_torchrl.viz.goal_maps.frontier_report` of the same maps.
    """
    from vds_torchrl.envs.maze import MazeEnv

    env, cfg = trainer.base_env, trainer.cfg
    task = getattr(env, "local", env)  # trainer.overlap: a proxy env (RemoteGoalEnv); its local copy tells the task
    path = Path(out_dir) / FIGURE_NAME.format(epoch=epoch)
    title = f"{cfg.env.name} · curriculum {trainer.curriculum.name} · epoch {epoch} · {trainer.env_steps:,} env steps"
    if isinstance(task, MazeEnv):
        maps = maze_goal_maps(trainer, grid)
        paths = [plot_maze_maps(maps, path, title)]
        if frontier:
            report = {"epoch": epoch, "env_steps": trainer.env_steps, "grid": grid, **frontier_report(maps)}
            paths.append(path.with_name(f"frontier_epoch{epoch:04d}.json"))
            paths[-1].write_text(json.dumps(report, indent=1) + "\n")
        return paths
    if is_ant_maze(task):
        return [plot_ant_maps(ant_goal_maps(trainer, grid), path, f"{title} · top-down (x, y)")]
    if is_fetch(task):
        return [plot_fetch_maps(fetch_goal_maps(trainer, grid * grid), path, f"{title} · top-down (x, y)")]
    log.debug("no goal-space figure for %s (only the mazes, Ant mazes and Fetch tasks have one)", cfg.env.id)
    return []


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vds-heatmaps",
        description="Goal-space figures (success, Q and goal distribution per goal) from a run's checkpoint.",
    )
    p.add_argument("target", type=Path, help="run folder (holding checkpoint.pt) or a checkpoint file")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <run>/figures)")
    p.add_argument(
        "--grid",
        type=int,
        default=None,
        help="grid points per axis (default: the run's viz.grid, else 41; Ant mazes: at most 15)",
    )
    p.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    p.add_argument(
        "--frontier", action="store_true", help="mazes: also write frontier_epochNNNN.json (mass vs uniform by region)"
    )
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
        paths = render_goal_figures(trainer, out_dir, trainer.epoch, grid=grid, frontier=args.frontier)
    if not paths:
        print(
            f"heatmaps: no goal-space figure for {trainer.cfg.env.id} (only mazes, Ant mazes, Fetch)", file=sys.stderr
        )
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The goal-space figures as a training-loop callback (``viz.every``)."""

from __future__ import annotations

from pathlib import Path

from vds_torchrl.trainers.callbacks import Callback, default_callbacks, epoch_due


class GoalFigures(Callback):
    """Every ``every`` epochs and after the last one: goal-space figures into ``<run>/figures``.

    Each figure also goes to the run's metric sinks (wandb: one ``viz/goal_space`` key, so
    wandb shows a step slider). On the mazes each figure comes with ``frontier_epochNNNN.json``
    (:func:`~vds_torchrl.viz.goal_maps.frontier_report` of the same maps: the Figure 4 claim, measured),
    which stays in the run folder when its checkpoint does not. Rendering restores every RNG stream
    it touches, so a run with figures gives the same metrics as one without.
    """

    def __init__(self, every: int, grid: int = 41) -> None:
        self.every, self.grid = int(every), int(grid)

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        if self.every and epoch_due(trainer, self.every):  # viz.every=0: no figures at all
            self.render(trainer)

    def render(self, trainer) -> list[Path]:
        from vds_torchrl.viz.heatmaps import render_goal_figures

        paths = render_goal_figures(trainer, trainer.run_dir / "figures", trainer.epoch, grid=self.grid, frontier=True)
        figures = [path for path in paths if path.suffix == ".png"]
        if figures and trainer.logger is not None:
            trainer.logger.log_image("goal_space", figures[-1], step=trainer.env_steps)
        return paths


def run_callbacks(cfg) -> list[Callback]:
    """Every callback a ``vds-train`` run of ``cfg`` gets: the trainer's own plus the figures."""
    figures = (GoalFigures(cfg.viz.every, cfg.viz.grid),) if cfg.viz.every else ()
    return default_callbacks(cfg, side_jobs=figures)

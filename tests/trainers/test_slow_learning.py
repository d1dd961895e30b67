"""Long learning checks (``nox -s slow``): the Baselines HER curve on FetchPush."""

from __future__ import annotations

import pytest

from vds_torchrl.trainers import Trainer
from vds_torchrl.viz.callbacks import run_callbacks


@pytest.mark.slow
def test_fetch_push_her_reaches_half_success_by_250k_steps(compose, tmp_path):
    """HER, Baselines schedule, 2 envs: eval success >= 0.5 by 250k env steps (50 epochs).

    The foundation issue's target, not met: seeds 0 and 1 stay at the do-nothing floor (0.07 and 0.09
    on 500 goals at 250k, against 0.068 met at reset). Continued to 500k they leave it late, seed 1
    from ~400k: 0.12 and 0.35 on the same goals at 500k (docs/results/README.md).
    """
    cfg = compose(["env=fetch_push", "logger=csv", "trainer.n_epochs=50", "trainer.progress_bar=false", "seed=0"])
    history = Trainer(cfg, tmp_path).train()
    assert history[-1]["env_steps"] == 250_000
    assert max(h["eval/success_rate"] for h in history[-5:]) >= 0.5, [h["eval/success_rate"] for h in history]


@pytest.mark.slow
def test_maze_a_her_learns(compose, tmp_path):
    """HER on MazeA, 30 epochs (30k steps): eval success climbs well above its first epochs.

    Measured (docs/results/maze, seeds 0-1): first 3 epochs 0.03-0.07, last 10 epochs mean 0.20-0.22,
    max 0.40. MazeA is far from solved at this budget.
    """
    cfg = compose(["env=maze_a", "logger=none", "trainer.n_epochs=30", "trainer.progress_bar=false", "seed=0"])
    success = [h["eval/success_rate"] for h in Trainer(cfg, tmp_path).train()]
    first, last = sum(success[:3]) / 3, sum(success[-10:]) / 10
    assert max(success[-10:]) >= 0.3 and last >= 2 * first, success


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_fetch_push_vds_her_curve(compose, tmp_path, seed):
    """VDS+HER on FetchPush for the same 250k steps as the HER curve; prints the curve for the issue note.

    ``vds_light`` (the released code's 256 x 40 ensemble schedule) is what docs/results/fetch_push measured
    (final policy on 500 goals: seed 0 0.35, seed 1 0.13);
    ``curriculum=vds`` (the paper's 1000 x 100) is about 5x slower on a CPU (benchmarks/vds_overhead.py).
    """
    cfg = compose(
        ["env=fetch_push", "curriculum=vds_light", "logger=csv", "trainer.progress_bar=false", f"seed={seed}"]
    )
    history = Trainer(cfg, tmp_path).train()
    print([(h["env_steps"], h["eval/success_rate"]) for h in history])
    assert history[-1]["env_steps"] == 250_000


@pytest.mark.slow
@pytest.mark.parametrize("maze", ["maze_a", "maze_b"])
@pytest.mark.parametrize("curriculum", ["vds_light", "uniform"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maze_curves_with_heatmaps(compose, tmp_path, maze, curriculum, seed):
    """Issue 4's learning check (docs/results/maze): 30 epochs, goal-space figures every 10 epochs."""
    cfg = compose(
        [
            f"env={maze}",
            f"curriculum={curriculum}",
            f"seed={seed}",
            "logger=csv",
            "trainer.n_epochs=30",
            "viz.every=10",
            "viz.grid=25",
            "trainer.progress_bar=false",
        ]
    )
    history = Trainer(cfg, tmp_path, callbacks=run_callbacks(cfg)).train()
    print([(h["env_steps"], h["eval/success_rate"]) for h in history])
    assert len(list((tmp_path / "figures").glob("goal_space_epoch*.png"))) == 3

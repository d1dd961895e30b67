"""Long learning checks (``nox -s slow``): each asserts the learning it is named for.

Margins come from the committed runs (``docs/results``) and are stated in each docstring. Noisy
evaluations are compared by their means (or by a 500-goal ``vds-eval`` of the final policy), never
by a maximum. Where a target is not met by the committed runs, the docstring says so and the test
fails honestly.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.evaluate import evaluate_checkpoint
from vds_torchrl.viz.callbacks import run_callbacks

RESULTS = Path(__file__).parents[2] / "docs" / "results"
#: 500-goal evaluations (eval seed 0) of the committed FetchPush runs at 250k env steps
FETCH_PUSH_250K = json.loads((RESULTS / "fetch_push" / "final_eval.json").read_text())
#: learning margin of the mazes: mean of the last 10 evaluations minus mean of the first 3
MAZE_MARGIN = 0.05


def her_fetch_push_250k(seed: int) -> float:
    """The committed HER run's 500-goal success at 250k steps for ``seed``."""
    (row,) = [r for r in FETCH_PUSH_250K if r["curriculum"] == "uniform" and r["seed"] == seed]
    return row["eval/success_rate"]


def learning_gain(history: list[dict]) -> tuple[float, list[float]]:
    success = [h["eval/success_rate"] for h in history]
    return sum(success[-10:]) / 10 - sum(success[:3]) / 3, success


def train_to_checkpoint(compose, tmp_path: Path, overrides: list[str]) -> list[dict]:
    cfg = compose([*overrides, "trainer.progress_bar=false"])
    trainer = Trainer(cfg, tmp_path)  # default callbacks: the final checkpoint is written
    try:
        return trainer.train()
    finally:
        trainer.close()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fetch_reach_learns_with_overlap(fetch_reach_default_run, seed):
    """``trainer.overlap=true`` (policy lag of one cycle): the default FetchReach run still ends >= 0.9
    on 100 goals for every seed, as the fp32 runs of ``test_fetch_reach_learns`` do.

    Measured 2026-12-22 (AVX2 machine, 1 thread, beside two training runs): see docs/results/speed/README.md.
    """
    success, history = fetch_reach_default_run([f"seed={seed}", "trainer.overlap=true"])
    print(f"overlap seed {seed}: per epoch {[round(h['eval/success_rate'], 2) for h in history]}, final {success:.2f}")
    assert success >= 0.9, (success, [h["eval/success_rate"] for h in history])


@pytest.mark.slow
def test_fetch_push_her_reaches_half_success_by_250k_steps(compose, tmp_path):
    """HER, Baselines schedule, 2 envs: the final policy meets >= 0.5 of 500 goals at 250k env steps.

    The foundation issue's target, not met: the committed seeds 0 and 1 score 0.074 and 0.092 on
    those goals at 250k (0.068 are met at reset). Continued to 500k they leave the floor late, seed
    1 from ~400k: 0.12 and 0.35 at 500k (docs/results/README.md).
    """
    history = train_to_checkpoint(compose, tmp_path, ["env=fetch_push", "logger=csv", "seed=0"])
    assert history[-1]["env_steps"] == 250_000
    final = evaluate_checkpoint(tmp_path, episodes=500, seed=0)
    assert final["eval/success_rate"] >= 0.5, final


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_fetch_push_vds_her_leaves_the_floor_before_her(compose, tmp_path, seed):
    """VDS+HER (``vds_light``) on FetchPush, 250k steps: on the 500 common goals, the final policy
    scores at least twice the do-nothing floor and no less than HER did at the same steps.

    Committed runs (docs/results/fetch_push): seed 0 0.348, seed 1 0.134, floor 0.068 (so 2x is
    0.136: seed 1 missed it by 0.002), HER 0.074 and 0.092. ``curriculum=vds`` (the paper's
    1000 x 100 ensemble schedule) is ~5x slower here (benchmarks/vds_overhead.py).
    """
    overrides = ["env=fetch_push", "curriculum=vds_light", "logger=csv", f"seed={seed}"]
    history = train_to_checkpoint(compose, tmp_path, overrides)
    assert history[-1]["env_steps"] == 250_000
    final = evaluate_checkpoint(tmp_path, episodes=500, seed=0)
    print(final)
    assert final["eval/success_rate"] >= 2 * final["eval/success_at_start"], final
    assert final["eval/success_rate"] >= her_fetch_push_250k(seed), final


@pytest.mark.slow
def test_maze_a_her_learns(compose, tmp_path):
    """HER on MazeA, 30 epochs (30k steps): the mean of the last 10 evaluations exceeds the mean of
    the first 3 by at least ``MAZE_MARGIN`` (0.05).

    Committed runs (docs/results/maze, uniform seeds 0-2): gains 0.153, 0.140, 0.152 (first 3
    epochs 0.07-0.10, last 10 0.22-0.24). A 20-episode evaluation has a std of ~0.09 at 0.2, so
    the gain's noise is ~0.06: the margin is a third of the measured gain.
    """
    cfg = compose(["env=maze_a", "logger=none", "trainer.n_epochs=30", "trainer.progress_bar=false", "seed=0"])
    gain, success = learning_gain(Trainer(cfg, tmp_path, callbacks=[]).train())
    assert gain >= MAZE_MARGIN, success


@pytest.mark.slow
@pytest.mark.parametrize("maze", ["maze_a", "maze_b"])
@pytest.mark.parametrize("curriculum", ["vds_light", "uniform"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maze_curves_with_heatmaps(compose, tmp_path, maze, curriculum, seed):
    """docs/results/maze's runs (30 epochs, figures every 10): every run learns by ``MAZE_MARGIN``,
    and VDS puts more probability on the frontier of the solved region than uniform goals do.

    Learning gains of the committed runs (last 10 minus first 3 evaluations): maze_a uniform 0.153,
    0.140, 0.152; maze_a vds_light 0.185, 0.197, 0.242; maze_b uniform 0.152, 0.085, 0.053;
    maze_b vds_light 0.168, 0.007, 0.103. maze_b vds_light seed 1 (0.007: its first three
    evaluations were high by chance, 0.233) misses the margin; the test fails there honestly.

    The frontier (``viz.goal_maps.frontier_mass``, grid 25): free grid goals whose neighbourhood holds
    both a goal the final policy reaches and one it does not. Uniform goals put exactly the
    frontier's share of the grid there; the paper's claim (and docs/results' reading of the
    figures) is that VDS puts more. Not met by this code's seed-0 runs at 30 epochs (2026-12-15):
    maze_a frontier mass 0.106 against a share of 0.109 (0.97x), maze_b 0.062 against 0.094 (0.66x).
    VDS there puts about 2x the uniform mass on goals the policy already reaches, deep inside the
    solved region (2.2x on solved goals >= 4 grid steps from any unsolved one), and less than
    uniform just outside it (0.75x and 0.51x within 2 steps). The test fails there honestly.
    """
    from vds_torchrl.viz.goal_maps import frontier_mass, maze_goal_maps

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
    trainer = Trainer(cfg, tmp_path, callbacks=run_callbacks(cfg))
    gain, success = learning_gain(trainer.train())
    assert len(list((tmp_path / "figures").glob("goal_space_epoch*.png"))) == 3
    mass, share = frontier_mass(maze_goal_maps(trainer, grid=25))
    trainer.close()
    print({"gain": gain, "success": success, "frontier_mass": mass, "frontier_share": share})
    assert gain >= MAZE_MARGIN, success
    assert 0 < share < 1, "no frontier: the policy reaches all or none of the grid goals"
    if curriculum == "uniform":
        assert mass == pytest.approx(share)
    else:
        assert mass > share, (mass, share)

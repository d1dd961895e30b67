"""The results pages as slow checks (``nox -s slow``): each runs or resumes its ``vds-reproduce`` stage
in ``docs/results`` (finished runs cost nothing) and asserts what the page reports.

Claims are compared on the stage's ``summary.csv`` (means over seeds of the final success); where the
committed runs do not show a claim, the test fails honestly and the page says so.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from vds_torchrl import reproduce, stages
from vds_torchrl.metrics_file import read_evaluations
from vds_torchrl.viz.results import read_curve

RESULTS = Path(__file__).parents[2] / "docs" / "results"


def _summary(stage: str) -> dict[tuple[str, str], dict]:
    with (RESULTS / stage / "plots" / "summary.csv").open() as f:
        return {(row["env"], row["curriculum"]): row for row in csv.DictReader(f)}


@pytest.mark.slow
def test_curriculum_zoo_page_has_every_curriculum_at_three_seeds():
    """Issue 14: MazeA/B x 8 curricula x 3 seeds x 50 epochs, with curves, table and figures."""
    assert reproduce.main(["curricula", "--results", str(RESULTS)]) == 0
    rows = _summary("curricula")
    for maze in ("maze_a", "maze_b"):
        for curriculum in stages.ZOO.split(","):
            assert int(rows[(maze, curriculum)]["seeds"]) == 3, (maze, curriculum)
            assert int(float(rows[(maze, curriculum)]["final_env_steps"])) == 50_000
    assert (RESULTS / "curricula" / "plots" / "performance_profile.png").is_file()


@pytest.mark.slow
def test_mazes_page_has_the_seeds_of_issue_17_at_100k():
    """Issue 17: MazeA/B/C at 100k, VDS-light, HER and the paper's GMM teachers at 5 seeds, the others at 3 or more."""
    assert reproduce.main(["mazes", "--results", str(RESULTS)]) == 0
    rows = _summary("mazes")
    five = ("vds_light", "uniform", *stages.GMM_TEACHERS.split(","))
    for maze in ("maze_a", "maze_b", "maze_c"):
        for curriculum in stages.ZOO.split(","):
            want = 5 if curriculum in five else 3
            assert int(rows[(maze, curriculum)]["seeds"]) >= want, (maze, curriculum)
            assert int(float(rows[(maze, curriculum)]["final_env_steps"])) == 100_000, (maze, curriculum)
    assert (RESULTS / "mazes" / "plots" / "performance_profile.png").is_file()


@pytest.mark.slow
def test_fetch_page_has_five_seeds_on_push_three_on_pick_and_place_and_vds_above_her_on_push():
    """Issue 17 / paper Figure 3: VDS-light and HER at 5 seeds on FetchPush and 3 on PickAndPlace, all to 500k and
    each evaluated on the stage's 500 common goals; on FetchPush the CIs of P(VDS-light > HER) exclude 0.5 (the
    page's "reproduced"); PickAndPlace's verdict is judged on docs/results/README.md, not asserted here."""
    assert reproduce.main(["fetch", "--results", str(RESULTS)]) == 0
    rows = _summary("fetch")
    evaluated = [
        (e["env"], e["curriculum"], e["env_steps"]) for e in read_evaluations(RESULTS / "fetch" / "final_eval.json")
    ]
    for env, seeds in (("fetch_push", 5), ("fetch_pick_and_place", 3)):
        for curriculum in ("vds_light", "uniform"):
            assert int(rows[(env, curriculum)]["seeds"]) == seeds, (env, curriculum)
            assert int(float(rows[(env, curriculum)]["final_env_steps"])) == 500_000, (env, curriculum)
            assert evaluated.count((env, curriculum, 500_000)) == seeds, (env, curriculum)
    her = rows[("fetch_push", "uniform")]
    assert float(her["p_improvement_ci_low"]) > 0.5 and float(her["auc_p_improvement_ci_low"]) > 0.5, her


@pytest.mark.slow
def test_ant_umaze_vds_her_and_her_above_goal_gan():
    """Issue 16 / paper Figure 5: on the Ant U-maze, VDS+HER and HER end above GoalGAN (2 seeds, 300k)."""
    assert reproduce.main(["ant", "--results", str(RESULTS)]) == 0
    rows = _summary("ant")
    final = {c: float(rows[("ant_umaze", c)]["final_success"]) for c in ("vds_light", "uniform", "goal_gan")}
    assert int(float(rows[("ant_umaze", "uniform")]["final_env_steps"])) >= 300_000
    assert final["vds_light"] > final["goal_gan"] and final["uniform"] > final["goal_gan"], final


@pytest.mark.slow
def test_backbones_page_strong_preset_reaches_0_8_on_fetch_push_by_250k_on_two_seeds():
    """Issue 15: the strong preset (``algo=ddpg_her_mrl``, precision=auto, 8 envs) is at eval success >= 0.8 on
    FetchPush at 250k env steps on each of its 2 seeds; the cheaper candidate ``ddpg_her_fast`` (3 seeds, one
    of which reaches it) and SAC+HER on MazeA with VDS-light and uniform goals (3 seeds, 30k) are on the page."""
    assert reproduce.main(["backbones", "--results", str(RESULTS)]) == 0
    with (RESULTS / "backbones" / "plots" / "summary.csv").open() as f:
        rows = {(row["env"], row["method"]): row for row in csv.DictReader(f)}
    want = {  # (env, line): (seeds, final env steps)
        ("fetch_push", "HER algo=ddpg_her_fast"): (3, 250_000),
        ("fetch_push", "HER algo=ddpg_her_mrl"): (2, 250_000),
        ("maze_a", "VDS-light+HER algo=sac_her"): (3, 30_000),
        ("maze_a", "HER algo=sac_her"): (3, 30_000),
    }
    for line, (seeds, steps) in want.items():
        assert (int(rows[line]["seeds"]), int(float(rows[line]["final_env_steps"]))) == (seeds, steps), line
    for seed in (0, 1):  # each seed's own evaluation at 250k (80 episodes), not the smoothed mean of the page
        run = RESULTS / "backbones" / "runs" / "fetch_push" / "ddpg_her_mrl_uniform" / f"seed={seed}"
        steps, success = read_curve(run / "metrics.jsonl", "env_steps", "eval/success_rate")
        assert steps[-1] == 250_000 and success[-1] >= 0.8, (seed, success[-1])


@pytest.mark.slow
def test_hand_page_has_both_methods_at_three_seeds_to_500k():
    """The paper's Hand panels, two of its tasks (``vds-reproduce hand``): VDS-light and HER at 3 seeds to 500k,
    with the statistics; the claim itself is judged on docs/results/README.md, not asserted here."""
    assert reproduce.main(["hand", "--results", str(RESULTS)]) == 0
    rows = _summary("hand")
    for env in ("hand_manipulate_block_rotate_z", "hand_manipulate_egg_rotate"):
        for curriculum in ("vds_light", "uniform"):
            assert int(rows[(env, curriculum)]["seeds"]) == 3, (env, curriculum)
            assert int(float(rows[(env, curriculum)]["final_env_steps"])) == 500_000
    assert (RESULTS / "hand" / "plots" / "performance_profile.png").is_file()

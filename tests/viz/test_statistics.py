"""rliable statistics of ``vds-plot`` on synthetic scores whose answers are known."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import trim_mean

from vds_torchrl.viz import plot_results as pr
from vds_torchrl.viz import statistics as st

pytest.importorskip("rliable")

# the fake run folders of vds-plot's own tests
_spec = importlib.util.spec_from_file_location(
    "plot_results_helpers", Path(__file__).parents[1] / "experiments" / "test_plot_results.py"
)
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)

REPS = 200  # enough for stable 95% percentiles of these small samples, fast enough for the suite
STABLE = (
    "iqm",
    "iqm_ci_low",
    "iqm_ci_high",
    "mean_ci_low",
    "mean_ci_high",
    "p_improvement",
    "p_improvement_ci_low",
    "p_improvement_ci_high",
)
SUMMARY = [
    "env",
    "task",
    "method",
    "curriculum",
    "her",
    "seeds",
    "seed_list",
    "final_env_steps",
    "final_success",
    "final_ci_low",
    "final_ci_high",
    "auc",
    "steps_to_0.5",
    "steps_to_0.9",
]


def scores(task, method, final, auc=None, curriculum=None, seeds=None):
    final = np.asarray(final, dtype=float)
    cur = curriculum or {"VDS+HER": "vds", "HER": "uniform"}.get(method, method.lower())
    return st.MethodScores(
        task=task,
        method=method,
        curriculum=cur,
        her=True,
        seeds=list(seeds if seeds is not None else range(len(final))),
        final=final,
        auc=final / 2 if auc is None else np.asarray(auc, dtype=float),
    )


def test_stat_columns_are_the_stable_names():
    assert st.STAT_FIELDS == STABLE + tuple("auc_" + c for c in STABLE)


def test_iqm_is_the_interquartile_mean_per_task_and_over_tasks():
    a = np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.8, 0.9, 1.0])  # IQM 0.45, mean 0.475: a plain mean is caught
    b = np.array([0.9, 0.0, 0.4, 0.6, 0.3, 1.0, 0.2, 0.7])
    auc_a = np.linspace(0.0, 0.7, 8) ** 2
    stats = st.compute_statistics(
        [scores("maze_a", "VDS+HER", a, auc=auc_a), scores("maze_b", "VDS+HER", b)], reps=REPS
    )
    task = stats.values[("maze_a", "VDS+HER")]
    assert task["iqm"] == pytest.approx(trim_mean(a, 0.25)) == pytest.approx(0.45)
    assert task["auc_iqm"] == pytest.approx(trim_mean(auc_a, 0.25))  # the AUC columns use the AUC scores
    assert task["iqm_ci_low"] <= task["iqm"] <= task["iqm_ci_high"]
    assert task["mean_ci_low"] <= a.mean() <= task["mean_ci_high"]
    agg = stats.values[(st.AGGREGATE, "VDS+HER")]
    assert agg["iqm"] == pytest.approx(trim_mean(np.concatenate([a, b]), 0.25))  # over runs x tasks, not task means
    (row,) = stats.aggregates
    assert row["final_success"] == pytest.approx((a.mean() + b.mean()) / 2) and row["seeds"] == 8
    assert task["p_improvement"] is None and agg["p_improvement"] is None  # the reference's own


def test_probability_of_improvement_exact_and_direction():
    ref = scores("maze_a", "VDS+HER", [0.1, 0.3, 0.5])
    her = scores("maze_a", "HER", [0.2])
    tie = scores("maze_a", "MEGA+HER", [0.5, 0.3, 0.3])  # of the 9 pairs the reference wins 2 and ties 3
    stats = st.compute_statistics([ref, her, tie], reps=REPS)
    assert stats.reference == "VDS+HER"
    assert stats.values[("maze_a", "HER")]["p_improvement"] == pytest.approx(2 / 3)  # P(VDS > HER), not P(HER > VDS)
    assert stats.values[("maze_a", "MEGA+HER")]["p_improvement"] == pytest.approx((2 + 3 / 2) / 9)
    p, lo, hi = st.probability_of_improvement(ref.final[:, None], her.final[:, None], reps=REPS)
    assert lo <= p <= hi and 0 <= lo and hi <= 1


def test_probability_of_improvement_of_known_distributions():
    rng = np.random.default_rng(1)
    tasks = ("maze_a", "maze_b", "maze_c")
    runs = []
    for t in tasks:
        runs.append(scores(t, "VDS+HER", rng.normal(0.6, 0.05, 10)))
        runs.append(scores(t, "HER", rng.normal(0.4, 0.05, 10)))
        runs.append(scores(t, "MEGA+HER", rng.normal(0.6, 0.05, 10)))  # the reference's distribution
    stats = st.compute_statistics(runs, reps=REPS)
    better = stats.values[(st.AGGREGATE, "HER")]
    # P(N(0.6, .05) > N(0.4, .05)) = Phi(0.2 / (0.05 sqrt 2)) = 0.998
    assert better["p_improvement"] > 0.97 and better["p_improvement_ci_low"] > 0.9
    same = stats.values[(st.AGGREGATE, "MEGA+HER")]
    assert abs(same["p_improvement"] - 0.5) < 0.15
    assert same["p_improvement_ci_low"] < 0.5 < same["p_improvement_ci_high"]
    for t in tasks:
        assert stats.values[(t, "HER")]["p_improvement"] > 0.9


def test_confidence_intervals_cover_the_true_value():
    """Over 30 independent synthetic sweeps the 95% CIs of mean and IQM hold the population value
    (0.5: the normal is symmetric) about 95% of the time, and a 50% CI is narrower."""
    rng = np.random.default_rng(2)
    hits = {"mean": 0, "iqm": 0}
    for i in range(30):
        matrix = rng.normal(0.5, 0.1, size=(10, 3))
        est = st.interval_estimates(matrix, reps=REPS, seed=i)
        for k in hits:
            hits[k] += est[k][1] <= 0.5 <= est[k][2]
    assert hits["mean"] >= 24 and hits["iqm"] >= 24  # 0.8 of 30; a wrong axis or level fails this
    wide, narrow = st.interval_estimates(matrix, reps=REPS), st.interval_estimates(matrix, reps=REPS, ci=50)
    assert narrow["mean"][2] - narrow["mean"][1] < 0.7 * (wide["mean"][2] - wide["mean"][1])


def test_unequal_seed_counts_and_a_single_seed():
    five = np.array([0.1, 0.2, 0.3, 0.4, 0.9])
    runs = [
        scores("maze_a", "VDS+HER", five),
        scores("maze_b", "VDS+HER", [0.5, 0.6, 0.7]),  # 3 seeds: the aggregate keeps seeds 0-2 of maze_a
        scores("maze_a", "HER", [0.2]),
        scores("maze_b", "HER", [0.8]),
    ]
    stats = st.compute_statistics(runs, reps=REPS)
    agg = stats.values[(st.AGGREGATE, "VDS+HER")]
    assert agg["iqm"] == pytest.approx(trim_mean([0.1, 0.2, 0.3, 0.5, 0.6, 0.7], 0.25))
    assert any("first 3 seeds" in n for n in stats.notes)
    single = stats.values[("maze_a", "HER")]
    assert single["iqm"] == single["iqm_ci_low"] == single["iqm_ci_high"] == pytest.approx(0.2)  # degenerate CI
    # P(VDS > HER) on maze_a: 3 of 5 runs beat 0.2, one ties; maze_b: none beats 0.8;
    # the aggregate (seeds 0-2 of maze_a: 0.1, 0.2, 0.3): (1.5 / 3 + 0) / 2
    assert single["p_improvement"] == pytest.approx(3.5 / 5)
    assert stats.values[(st.AGGREGATE, "HER")]["p_improvement"] == pytest.approx(0.25)
    assert [r["seeds"] for r in stats.aggregates] == [3, 1]


def test_a_method_run_on_one_task_has_no_aggregate_row():
    """The fetch stage's case: HER on two tasks, VDS on one. VDS's aggregate would repeat its task row
    under another name, and P(VDS > HER) of HER's aggregate would be the one shared task's P."""
    runs = [
        scores("push", "VDS+HER", [0.9, 0.95, 0.99]),
        scores("push", "HER", [0.3, 0.5, 0.7]),
        scores("pick", "HER", [0.4, 0.5, 0.6]),
    ]
    stats = st.compute_statistics(runs, reps=REPS)
    assert (st.AGGREGATE, "VDS+HER") not in stats.values
    assert [r["method"] for r in stats.aggregates] == ["HER"]
    her = stats.values[(st.AGGREGATE, "HER")]
    assert her["iqm"] == pytest.approx(trim_mean([0.3, 0.5, 0.7, 0.4, 0.5, 0.6], 0.25))  # over both of its tasks
    assert her["p_improvement"] is None and her["auc_p_improvement"] is None
    assert stats.values[("push", "HER")]["p_improvement"] == pytest.approx(1.0)  # the task row keeps its P
    assert any("no aggregate of VDS+HER" in n and "push" in n for n in stats.notes)
    rows = st.with_statistics([{"env": "push", "method": "VDS+HER"}], stats)
    assert [(r["env"], r["method"]) for r in rows] == [("push", "VDS+HER"), (st.AGGREGATE, "HER")]


def test_reproducible_and_the_global_rng_untouched():
    runs = [scores("maze_a", "VDS+HER", [0.1, 0.5, 0.6, 0.9]), scores("maze_a", "HER", [0.2, 0.4, 0.7])]
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    a = st.compute_statistics(runs, reps=REPS, seed=5).values
    assert np.array_equal(np.random.get_state()[1], before)
    b = st.compute_statistics(runs, reps=REPS, seed=5).values
    c = st.compute_statistics(runs, reps=REPS, seed=6).values
    assert a == b and a != c
    # a number does not depend on which other methods are in the sweep
    alone = st.compute_statistics(runs[:1], reps=REPS, seed=5).values
    assert alone[("maze_a", "VDS+HER")] == a[("maze_a", "VDS+HER")]


def test_reference_method():
    light = scores("maze_a", "VDS-light+HER", [0.5], curriculum="vds_light")
    vds, her = scores("maze_a", "VDS+HER", [0.5]), scores("maze_a", "HER", [0.5])
    assert st.resolve_reference([her, light, vds]) == "VDS+HER"
    assert st.resolve_reference([her, light]) == "VDS-light+HER"
    assert st.resolve_reference([her, vds], "uniform") == "HER" == st.resolve_reference([her, vds], "HER")
    assert st.resolve_reference([her]) is None
    with pytest.raises(ValueError, match="neither a line nor a curriculum"):
        st.resolve_reference([her, vds], "goal_gan")
    stats = st.compute_statistics([her], reps=REPS)
    assert stats.values[("maze_a", "HER")]["p_improvement"] is None and "no VDS line" in stats.notes[0]


def test_performance_profile_figure_is_written(tmp_path):
    rng = np.random.default_rng(3)
    runs = [scores(t, m, rng.random(4)) for t in ("maze_a", "maze_b") for m in ("VDS+HER", "HER")]
    paths = st.performance_profile_figure(runs, tmp_path / "pp", ("png", "pdf"), pr.METHOD_COLORS, reps=50)
    assert paths == [tmp_path / "pp.png", tmp_path / "pp.pdf"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[0].stat().st_size > 5000


# VDS+HER clearly above HER on both mazes: every VDS run beats every HER run
VDS = {0: [0.2, 0.5, 0.8], 1: [0.3, 0.6, 0.9], 2: [0.4, 0.7, 1.0]}
HER = {0: [0.0, 0.1, 0.2], 1: [0.1, 0.2, 0.3]}


def test_vds_plot_writes_the_statistics(tmp_path):
    root = tmp_path / "sweep"
    for env, env_id in (("maze_a", "vds_torchrl/MazeA-v0"), ("maze_b", "vds_torchrl/MazeB-v0")):
        for cur, runs in (("vds", VDS), ("uniform", HER)):
            for seed, vals in runs.items():
                helpers.make_run(root, env, cur, seed, vals, steps=[100, 200, 300], env_id=env_id)
    fast = ["--n-boot", "50", "--stats-reps", str(REPS), "--formats", "png"]
    assert pr.main([str(root), "--out", str(tmp_path / "o"), *fast]) == 0
    out = tmp_path / "o"
    with (out / "summary.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert reader.fieldnames == SUMMARY + list(STABLE) + ["auc_" + c for c in STABLE]
    assert [(r["task"], r["method"]) for r in rows] == [
        ("MazeA", "VDS+HER"),
        ("MazeA", "HER"),
        ("MazeB", "VDS+HER"),
        ("MazeB", "HER"),
        ("aggregate", "VDS+HER"),
        ("aggregate", "HER"),
    ]
    by = {(r["task"], r["method"]): r for r in rows}
    assert by[("MazeA", "VDS+HER")]["p_improvement"] == "" and by[("aggregate", "VDS+HER")]["auc_p_improvement"] == ""
    for task in ("MazeA", "aggregate"):
        her = by[(task, "HER")]
        assert float(her["p_improvement"]) == 1.0 == float(her["auc_p_improvement"])
        assert float(her["iqm_ci_low"]) <= float(her["iqm"]) <= float(her["iqm_ci_high"])
    assert float(by[("aggregate", "VDS+HER")]["final_success"]) == pytest.approx(0.9)
    assert float(by[("MazeA", "VDS+HER")]["final_success"]) == pytest.approx(0.9)  # the old columns unchanged
    md = (out / "summary.md").read_text()
    assert "| IQM final | IQM AUC | P(VDS+HER > X) final | P(VDS+HER > X) AUC |" in md
    assert "| aggregate | HER | 2 | 0.250 [" in md and "| 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in md
    assert (out / "performance_profile.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # the reference is a parameter; an unknown one is an error; --no-stats writes today's tables
    assert pr.main([str(root), "--out", str(tmp_path / "r"), "--reference", "uniform", *fast]) == 0
    assert float(helpers.read_summary(tmp_path / "r")["VDS+HER"]["p_improvement"]) == 0.0
    assert pr.main([str(root), "--out", str(tmp_path / "x"), "--reference", "riac", *fast]) == 2
    assert pr.main([str(root), "--out", str(tmp_path / "n"), "--no-stats", *fast]) == 0
    with (tmp_path / "n" / "summary.csv").open() as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == SUMMARY and len(list(reader)) == 4
    assert not (tmp_path / "n" / "performance_profile.png").exists()

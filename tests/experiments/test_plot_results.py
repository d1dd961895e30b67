"""``vds-plot`` numbers on hand-made run folders whose table values are known exactly."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from vds_torchrl.viz import plot_results as pr

STEPS = [100, 200, 300, 400]
# VDS+HER on maze_a, 3 seeds; mean = [0.25, 0.5, 5/6, 11/12]: reaches 0.5 at 200 and 0.9 at 400
VDS = {0: [0.0, 0.5, 0.75, 1.0], 1: [0.25, 0.5, 0.75, 1.0], 2: [0.5, 0.5, 1.0, 0.75]}
# HER on maze_a, 2 seeds; mean = [0, 0.25, 0.375, 0.5]: reaches 0.5 at 400, never 0.9
HER = {0: [0.0, 0.25, 0.5, 0.5], 1: [0.0, 0.25, 0.25, 0.5]}


def make_run(
    root: Path,
    env: str,
    curriculum: str,
    seed: int,
    values,
    steps=STEPS,
    her=True,
    overrides=(),
    env_id="vds_torchrl/MazeA-v0",
    subdir: str | None = None,
) -> Path:
    d = root / (subdir or f"{env}/{curriculum}/seed={seed}")
    (d / ".hydra").mkdir(parents=True)
    cfg = OmegaConf.create(
        {"env": {"name": env, "id": env_id}, "curriculum": {"name": curriculum, "ensemble_size": 3}}
        | {"algo": {"her": {"enabled": her}}, "seed": seed}
    )
    for key, _, value in (o.partition("=") for o in overrides):
        if "." in key and not key.startswith(("hydra.", "viz.")):  # the resolved config holds what a run set
            OmegaConf.update(cfg, key, yaml.safe_load(value), force_add=True)
    OmegaConf.save(cfg, d / ".hydra" / "config.yaml")
    ov = [f"env={env}", f"curriculum={curriculum}", f"seed={seed}", *overrides]
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in ov))
    with (d / "metrics.jsonl").open("w") as f:
        for epoch, (s, v) in enumerate(zip(steps, values, strict=True), 1):
            f.write(
                json.dumps({"epoch": epoch, "env_steps": s, "eval/success_rate": v, "train/loss_actor": 0.1}) + "\n"
            )
    return d


def read_summary(out: Path) -> dict[str, dict]:
    with (out / "summary.csv").open() as f:
        return {row["method"]: row for row in csv.DictReader(f)}


@pytest.fixture
def sweep(tmp_path):
    root = tmp_path / "sweep"
    for seed, vals in VDS.items():
        make_run(root, "maze_a", "vds", seed, vals)
    for seed, vals in HER.items():
        make_run(root, "maze_a", "uniform", seed, vals)
    return root


def test_table_equals_hand_computation(sweep, capsys):
    assert pr.main([str(sweep), "--n-boot", "500", "--stats-reps", "50"]) == 0
    out = sweep / "plots"
    rows = read_summary(out)
    assert set(rows) == {"VDS+HER", "HER"}
    vds, her = rows["VDS+HER"], rows["HER"]
    m = [0.25, 0.5, 5 / 6, 11 / 12]
    assert vds["seeds"] == "3" and vds["seed_list"] == "0 1 2" and her["seeds"] == "2"
    assert float(vds["final_success"]) == pytest.approx(11 / 12)
    assert float(vds["auc"]) == pytest.approx(100 * ((m[0] + m[1]) / 2 + (m[1] + m[2]) / 2 + (m[2] + m[3]) / 2) / 300)
    assert (vds["steps_to_0.5"], vds["steps_to_0.9"]) == ("200", "400")
    assert float(her["final_success"]) == pytest.approx(0.5)
    assert float(her["auc"]) == pytest.approx(100 * (0.125 + 0.3125 + 0.4375) / 300)
    assert (her["steps_to_0.5"], her["steps_to_0.9"]) == ("400", "")
    # the final CI: bootstrap means of 3 values {1, 1, 0.75} lie in [0.75, 1]
    assert 0.75 <= float(vds["final_ci_low"]) <= 11 / 12 <= float(vds["final_ci_high"]) <= 1.0
    md = (out / "summary.md").read_text()
    assert "| MazeA | VDS+HER | 3 | 0.917 [" in md and "| 200 | 400 |" in md and "| 400 | — |" in md
    for name in ("eval_success_rate.png", "eval_success_rate.pdf", "curves.csv"):
        assert (out / name).stat().st_size > 0
    with (out / "curves.csv").open() as f:
        curve = [r for r in csv.DictReader(f) if r["method"] == "VDS+HER"]
    assert [int(r["env_steps"]) for r in curve] == STEPS
    assert [float(r["mean"]) for r in curve] == pytest.approx(m)
    assert "VDS+HER" in capsys.readouterr().out


def test_bootstrap_band():
    low, high = pr.bootstrap_band(np.array([[0.0], [1.0]]), n_boot=4000)
    assert (low[0], high[0]) == (0.0, 1.0)  # means of 2 draws: 0, 0.5, 1 with probability 1/4, 1/2, 1/4
    one = np.array([[0.3, 0.6]])
    assert np.array_equal(pr.bootstrap_band(one)[0], one[0]) and np.array_equal(pr.bootstrap_band(one)[1], one[0])
    y = np.random.default_rng(0).random((5, 7))
    a, b = pr.bootstrap_band(y, seed=3), pr.bootstrap_band(y, seed=3)
    assert np.array_equal(a[0], b[0]) and np.all(a[0] <= y.mean(0)) and np.all(y.mean(0) <= a[1])


def test_runs_of_unequal_length_use_common_steps(tmp_path, capsys):
    root = tmp_path / "sweep"
    make_run(root, "maze_a", "vds", 0, [0.0, 0.5, 1.0, 1.0])
    make_run(root, "maze_a", "vds", 1, [0.5, 0.5, 0.5], steps=STEPS[:3])  # still running
    assert pr.main([str(root), "--out", str(tmp_path / "o"), "--stats-reps", "50"]) == 0
    row = read_summary(tmp_path / "o")["VDS+HER"]
    assert row["final_env_steps"] == "300" and float(row["final_success"]) == pytest.approx(0.75)
    assert "common to all 2" in capsys.readouterr().err


def test_swept_overrides_become_lines_and_line_keys(tmp_path):
    root = tmp_path / "sweep"
    for k in (2, 5):
        for seed in (0, 1):
            make_run(
                root,
                "fetch_push",
                "vds",
                seed,
                [0.1 * k, 0.2 * k],
                steps=[5000, 10000],
                env_id="FetchPush-v4",
                overrides=[f"curriculum.ensemble_size={k}", "trainer.n_epochs=2", "hydra.launcher.n_jobs=2"],
                subdir=f"fetch_push/vds_K={k}/seed={seed}",
            )
    make_run(
        root,
        "fetch_push",
        "vds",
        0,
        [0.0, 0.0],
        steps=[5000, 10000],
        her=False,
        env_id="FetchPush-v4",
        overrides=["curriculum.ensemble_size=2", "trainer.n_epochs=2", "viz.every=10"],
        subdir="fetch_push/vds_noher/seed=0",
    )
    assert pr.main([str(root), "--out", str(tmp_path / "a"), "--stats-reps", "50"]) == 0
    rows = read_summary(tmp_path / "a")
    # the constant override (trainer.n_epochs), hydra.* and viz.* are not part of the line label
    assert set(rows) == {"VDS+HER ensemble_size=2", "VDS+HER ensemble_size=5", "VDS ensemble_size=2"}
    assert rows["VDS+HER ensemble_size=5"]["seeds"] == "2" and rows["VDS+HER ensemble_size=5"]["task"] == "FetchPush"
    assert float(rows["VDS+HER ensemble_size=5"]["final_success"]) == pytest.approx(1.0)
    assert pr.main([str(root), "--out", str(tmp_path / "b"), "--line", "algo.her.enabled", "--stats-reps", "50"]) == 0
    assert set(read_summary(tmp_path / "b")) == {"enabled=True", "enabled=False"}


def test_an_override_restating_the_resolved_value_splits_no_line(tmp_path):
    """A run that typed a value its preset already has (``algo.normalizer.eps=0.0001`` where another run of the task
    got 1e-4 from its yaml) is on the same line; a run whose resolved value differs is not."""
    root = tmp_path / "sweep"
    typed = [[], ["algo.normalizer.eps=0.0001"], ["algo.normalizer.eps=0.01"]]
    for seed, overrides in enumerate(typed):
        d = make_run(root, "maze_a", "uniform", seed, [0.1, 0.2], steps=[1000, 2000], overrides=overrides)
        cfg = OmegaConf.load(d / ".hydra" / "config.yaml")
        if not overrides:  # the preset's own value, not typed
            OmegaConf.update(cfg, "algo.normalizer.eps", 1e-4, force_add=True)
            OmegaConf.save(cfg, d / ".hydra" / "config.yaml")
    assert pr.main([str(root), "--out", str(tmp_path / "out"), "--stats-reps", "50"]) == 0
    rows = read_summary(tmp_path / "out")
    assert {m: r["seeds"] for m, r in rows.items() if r["env"] == "maze_a"} == {"HER": "2", "HER eps=0.01": "1"}


def test_tasks_follow_the_env_registry(tmp_path):
    """Rows and panels follow ``ENVS`` (matched by env name or id); envs it does not know come last, by name."""
    from vds_torchrl.envs.registry import ENVS

    root = tmp_path / "sweep"
    envs = {
        "maze_a": ENVS["maze_a"].id,
        "zeta_custom": "Zeta-v0",
        "fetch_push": ENVS["fetch_push"].id,
        "alpha_custom": "Alpha-v0",
        "slide_renamed": ENVS["fetch_slide"].id,  # a known id under another name
        "hand_reach": ENVS["hand_reach"].id,
        "fetch_reach": ENVS["fetch_reach"].id,
    }
    for env, env_id in envs.items():
        make_run(root, env, "vds", 0, [0.5, 0.5], steps=[10, 20], env_id=env_id)
    assert (
        pr.main([str(root), "--out", str(tmp_path / "o"), "--n-boot", "10", "--formats", "png", "--stats-reps", "50"])
        == 0
    )
    with (tmp_path / "o" / "summary.csv").open() as f:
        order = [row["env"] for row in csv.DictReader(f) if row["task"] != "aggregate"]  # then the aggregate rows
    assert order == [
        "fetch_reach",
        "fetch_push",
        "slide_renamed",
        "hand_reach",
        "maze_a",
        "alpha_custom",
        "zeta_custom",
    ]


def test_run_without_hydra_files_uses_the_folder_layout(tmp_path):
    d = tmp_path / "sweep" / "maze_b" / "uniform" / "seed=4"
    d.mkdir(parents=True)
    (d / "metrics.jsonl").write_text(json.dumps({"env_steps": 1000, "eval/success_rate": 0.5}) + "\n\n{cut")
    run = pr.load_run(d)
    assert (run.env, run.curriculum, run.seed, run.her) == ("maze_b", "uniform", 4, True)
    assert run.steps.tolist() == [1000.0] and run.values.tolist() == [0.5]  # blank and truncated lines skipped


def test_nothing_to_plot(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert pr.main([str(tmp_path / "empty")]) == 2
    assert "no run folder" in capsys.readouterr().err
    assert pr.main([str(tmp_path / "missing")]) == 2


def test_metric_helpers():
    steps, mean = np.array([0.0, 10.0, 30.0]), np.array([0.0, 1.0, 1.0])
    assert pr.area_under_curve(steps, mean) == pytest.approx((5 + 20) / 30)
    assert pr.area_under_curve(np.array([7.0]), np.array([0.4])) == pytest.approx(0.4)
    assert pr.steps_to(steps, mean, 0.5) == 10.0 and pr.steps_to(steps, mean, 1.5) is None
    assert pr.method_name("vds", True) == "VDS+HER" and pr.method_name("uniform", False) == "DDPG"


def test_smoothing_is_a_trailing_mean_per_run(sweep):
    assert np.allclose(pr.trailing_mean(np.array([0.0, 1.0, 2.0, 3.0]), 2), [0.0, 0.5, 1.5, 2.5])
    assert np.array_equal(pr.trailing_mean(np.array([0.2, 0.4]), 1), [0.2, 0.4])
    assert pr.main([str(sweep), "--n-boot", "200", "--smooth", "2", "--stats-reps", "50"]) == 0
    rows = read_summary(sweep / "plots")
    # VDS seeds' last two points: (0.75, 1), (0.75, 1), (1, 0.75) -> 0.875 each
    assert float(rows["VDS+HER"]["final_success"]) == pytest.approx(0.875)
    assert "trailing mean over 2" in (sweep / "plots" / "summary.md").read_text()
    assert pr.main([str(sweep), "--smooth", "0"]) == 2


def test_every_curriculum_has_a_name_and_its_own_colour():
    from vds_torchrl.curriculum import CURRICULA
    from vds_torchrl.viz.plot_results import METHOD_COLORS, METHOD_ORDER, method_name

    names = [method_name(c, True) for c in [*CURRICULA.names(), "vds_light"]]
    assert all("_" not in n for n in names), names  # paper names, not config names
    assert set(names) <= set(METHOD_ORDER) and set(names) <= set(METHOD_COLORS)
    assert len(set(METHOD_COLORS.values())) == len(METHOD_COLORS)  # no two methods share a colour


def test_table_warns_when_methods_end_at_different_steps():
    rows = [
        {"task": "MazeA", "method": "HER", "final_env_steps": 40_000},
        {"task": "MazeA", "method": "VDS+HER", "final_env_steps": 100_000},
        {"task": "MazeB", "method": "HER", "final_env_steps": 100_000},
        {"task": "MazeB", "method": "VDS+HER", "final_env_steps": 100_000},
    ]
    (note,) = pr.unequal_budget_notes(rows)
    assert "MazeA" in note and "HER 40,000" in note and "MazeB" not in note


def test_table_warns_about_methods_with_one_seed():
    rows = [
        {"task": "MazeA", "method": "HER", "seeds": 5},
        {"task": "MazeA", "method": "ALP-GMM+HER", "seeds": 1},
        {"task": "MazeB", "method": "ALP-GMM+HER", "seeds": 3},
        {"task": "aggregate", "method": "RIAC+HER", "seeds": 1},  # an aggregate row is not a task
    ]
    (note,) = pr.single_seed_notes(rows)
    assert note.startswith("**One seed only**: ALP-GMM+HER (MazeA);")  # only the task where it has one seed
    assert pr.single_seed_notes(rows[:1]) == []


def test_lines_vary_per_task_and_name_algo_presets(tmp_path):
    """A budget that differs only between tasks, or a resume, keeps one line per method (so the aggregate pairs them);
    two algo presets on one task are two lines, named by the preset (not merged as one 'HER'), and a
    non-DDPG preset is named even where every run of the task uses it."""
    root = tmp_path / "sweep"
    for env, epochs in (("maze_a", 2), ("maze_b", 3)):
        for seed in (0, 1):
            resumed = ["resume=auto"] * seed  # a resumed run is on the same line as a fresh one
            overrides = [f"trainer.n_epochs={epochs}", *resumed]
            make_run(root, env, "uniform", seed, [0.1, 0.2], steps=[1000, 2000], overrides=overrides)
    for algo, value in (("ddpg_her_fast", 0.8), ("ddpg_her", 0.1)):
        for seed in (0, 1):
            make_run(
                root,
                "fetch_push",
                "uniform",
                seed,
                [0.0, value],
                steps=[5000, 10000],
                env_id="FetchPush-v4",
                overrides=[f"algo={algo}"],
                subdir=f"fetch_push/{algo}/seed={seed}",
            )
    assert pr.main([str(root), "--out", str(tmp_path / "out"), "--stats-reps", "50"]) == 0
    with (tmp_path / "out" / "summary.csv").open() as f:
        rows = {(r["env"], r["method"]): r for r in csv.DictReader(f)}
    assert {m for e, m in rows if e == "maze_a"} == {"HER"} and {m for e, m in rows if e == "maze_b"} == {"HER"}
    assert {m for e, m in rows if e == "fetch_push"} == {"HER", "HER algo=ddpg_her_fast"}
    assert float(rows[("fetch_push", "HER algo=ddpg_her_fast")]["final_success"]) == pytest.approx(0.8)
    make_run(root, "maze_c", "uniform", 0, [0.1, 0.2], steps=[1000, 2000], overrides=["algo=sac_her"])
    assert pr.main([str(root), "--out", str(tmp_path / "out2"), "--stats-reps", "50"]) == 0
    assert "HER algo=sac_her" in (tmp_path / "out2" / "summary.csv").read_text()


def test_an_extended_run_stays_on_its_line_and_max_steps_cuts_the_curves(tmp_path, capsys):
    """The Ant stage's case: one method's runs resumed with a larger ``trainer.n_epochs`` went past the others.
    The budget splits no line (it changes no point of the curve), and ``--max-steps`` compares every
    method at the stage's budget; without it the table says the finals are at different steps."""
    root = tmp_path / "sweep"
    for seed in (0, 1):
        make_run(root, "maze_a", "uniform", seed, [0.1, 0.2], steps=[1000, 2000])
        extended = ["trainer.n_epochs=100"] * (seed == 0)  # seed 1 extended from the yaml's budget too
        make_run(root, "maze_a", "vds", seed, [0.3, 0.4, 0.9], steps=[1000, 2000, 3000], overrides=extended)
    assert pr.main([str(root), "--out", str(tmp_path / "all"), "--stats-reps", "50"]) == 0
    rows = read_summary(tmp_path / "all")
    assert set(rows) == {"VDS+HER", "HER"} and rows["VDS+HER"]["seeds"] == "2"
    assert rows["VDS+HER"]["final_env_steps"] == "3000"
    assert "different env_steps" in (tmp_path / "all" / "summary.md").read_text()
    assert pr.main([str(root), "--out", str(tmp_path / "cut"), "--max-steps", "2000", "--stats-reps", "50"]) == 0
    rows = read_summary(tmp_path / "cut")
    assert rows["VDS+HER"]["final_env_steps"] == "2000"
    assert float(rows["VDS+HER"]["final_success"]) == pytest.approx(0.4)
    md = (tmp_path / "cut" / "summary.md").read_text()
    assert "Curves cut at 2,000 env_steps" in md and "different env_steps" not in md
    capsys.readouterr()
    assert pr.main([str(root), "--out", str(tmp_path / "bad"), "--max-steps", "0"]) == 2
    assert capsys.readouterr().err.strip() == "vds-plot: --max-steps must be >= 1, got 0"


def test_a_legend_of_long_line_names_stays_inside_the_figure(tmp_path, monkeypatch):
    """Speed-mode lines ("VDS-light+HER precision=bf16") once ran off both edges of a one-panel figure."""
    root = tmp_path / "sweep"
    for name, overrides in (
        ("plain", []),
        ("bf16", ["trainer.precision=bf16"]),
        ("overlap", ["trainer.overlap=true"]),
        ("compiled", ["trainer.compile=true"]),
    ):
        make_run(root, "maze_a", "vds_light", 0, [0.1, 0.2, 0.3, 0.4], overrides=overrides, subdir=f"{name}/seed=0")
    figures = []
    real_save = pr.save_figure

    def keep(fig, out_base, formats):
        fig.canvas.draw()
        figures.append((fig.bbox, fig.legends[0].get_window_extent(), len(fig.legends[0].get_texts())))
        return real_save(fig, out_base, formats)

    monkeypatch.setattr(pr, "save_figure", keep)
    assert pr.main([str(root), "--out", str(tmp_path / "out"), "--no-stats", "--formats", "png"]) == 0
    (page, legend, entries), *_ = figures
    assert entries == 4
    assert page.x0 <= legend.x0 and legend.x1 <= page.x1 and page.y0 <= legend.y0, (page, legend)

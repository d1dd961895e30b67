"""A real 2 x 2 multirun through the joblib launcher, then ``vds-plot`` on its folder tree.

One sweep (4 tiny maze runs, two at a time) is shared by the tests of this module.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml
from exp_helpers import FAST, offline_env, run, vds_plot, vds_train

N_EPOCHS = 3
SEEDS = (0, 1)


# 2 seeds x 2 curricula on one maze (the sweep folder is keyed by env/curriculum)
AXES = ["env=maze_a", "curriculum=uniform,vds"]
GROUPS = [("maze_a", "uniform"), ("maze_a", "vds")]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    cmd = [
        *vds_train(),
        "-m",
        *AXES,
        f"seed={','.join(map(str, SEEDS))}",
        *FAST,
        "logger=none",
        f"trainer.n_epochs={N_EPOCHS}",
        "trainer.n_cycles=1",
        "hydra/launcher=parallel",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={root}",
    ]
    out = run(cmd, offline_env(root.parent / f"{root.name}_env"), timeout=400, cwd=root.parent)
    assert out.returncode == 0, (out.stdout[-3000:], out.stderr[-3000:])
    return root, GROUPS, out


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_sweep_writes_the_expected_tree(sweep):
    root, groups, out = sweep
    assert "Joblib.Parallel(n_jobs=2" in out.stdout + out.stderr  # the jobs went through the joblib launcher
    assert (root / "multirun.yaml").is_file()
    run_dirs = sorted(p.parent for p in root.rglob("metrics.jsonl"))
    expected = sorted(root / env / cur / f"seed={s}" for env, cur in groups for s in SEEDS)
    assert run_dirs == expected
    for d in run_dirs:
        for name in ("config.yaml", "hydra.yaml", "overrides.yaml"):
            assert (d / ".hydra" / name).is_file()
        cfg = yaml.safe_load((d / ".hydra" / "config.yaml").read_text())
        assert f"seed={cfg['seed']}" == d.name and cfg["curriculum"]["name"] == d.parent.name
        assert cfg["env"]["name"] == d.parent.parent.name
        hydra_cfg = yaml.safe_load((d / ".hydra" / "hydra.yaml").read_text())["hydra"]
        assert hydra_cfg["launcher"]["_target_"].endswith("JoblibLauncher")
        assert hydra_cfg["job"]["env_set"]["OMP_NUM_THREADS"] == "1"  # each job pinned to one thread
        rows = read_jsonl(d / "metrics.jsonl")
        assert [r["epoch"] for r in rows] == list(range(1, N_EPOCHS + 1))
        assert [r["env_steps"] for r in rows] == [2 * 10 * e for e in range(1, N_EPOCHS + 1)]  # 2 envs x T=10
        assert (d / "checkpoint.pt").is_file()


def hand_summary(run_dirs: list[Path]) -> dict:
    """The table's numbers recomputed from the metric files with plain Python."""
    curves = [{r["env_steps"]: r["eval/success_rate"] for r in read_jsonl(d / "metrics.jsonl")} for d in run_dirs]
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    mean = [sum(c[s] for c in curves) / len(curves) for s in steps]
    area = sum((steps[i + 1] - steps[i]) * (mean[i] + mean[i + 1]) / 2 for i in range(len(steps) - 1))
    first = {t: next((s for s, m in zip(steps, mean, strict=True) if m >= t), None) for t in (0.5, 0.9)}
    return {
        "seeds": len(curves),
        "final_success": mean[-1],
        "auc": area / (steps[-1] - steps[0]),
        "final_env_steps": steps[-1],
        "steps_to_0.5": first[0.5],
        "steps_to_0.9": first[0.9],
    }


def test_vds_plot_on_the_sweep(sweep, tmp_path):
    root, groups, _ = sweep
    out_dir = tmp_path / "plots"
    out = run([*vds_plot(), str(root), "--out", str(out_dir)], offline_env(tmp_path), timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    for name in ("eval_success_rate.png", "eval_success_rate.pdf"):
        assert (out_dir / name).stat().st_size > 1000
    assert (out_dir / "eval_success_rate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out_dir / "eval_success_rate.pdf").read_bytes()[:5] == b"%PDF-"
    with (out_dir / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(groups)
    by_group = {(r["env"], r["curriculum"]): r for r in rows}
    assert set(by_group) == set(groups)
    for (env, cur), row in by_group.items():
        expected = hand_summary([root / env / cur / f"seed={s}" for s in SEEDS])
        assert int(row["seeds"]) == expected["seeds"] == len(SEEDS)
        assert row["seed_list"] == " ".join(map(str, SEEDS))
        assert int(row["final_env_steps"]) == expected["final_env_steps"]
        assert float(row["final_success"]) == pytest.approx(expected["final_success"], abs=1e-12)
        assert float(row["auc"]) == pytest.approx(expected["auc"], abs=1e-12)
        for t in ("steps_to_0.5", "steps_to_0.9"):
            assert row[t] == ("" if expected[t] is None else str(expected[t]))
        assert float(row["final_ci_low"]) <= float(row["final_success"]) <= float(row["final_ci_high"])
    md = (out_dir / "summary.md").read_text()
    assert md.count("\n| Maze") == len(groups) and "steps to 0.5" in md


def test_joblib_jobs_can_run_worker_process_envs(tmp_path):
    # inside a loky job the default multiprocessing context is loky's: the env workers must not use it
    root = tmp_path / "sweep"
    cmd = [*vds_train(), "-m", "env=fetch_reach", "env.workers=true", "seed=0,1", *FAST, "logger=none"]
    cmd += ["hydra/launcher=parallel", "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={root}"]
    out = run(cmd, offline_env(tmp_path / "env"), timeout=400, cwd=tmp_path)
    assert out.returncode == 0, (out.stdout[-3000:], out.stderr[-3000:])
    assert len(list(root.rglob("metrics.jsonl"))) == 2


@pytest.mark.parametrize("launcher", ["basic", "parallel"])
def test_a_failing_run_does_not_stop_the_rest_of_its_sweep(tmp_path, launcher):
    """One bad job of a multirun fails in one line; the jobs after it still run; the sweep exits 1.

    (A ``sys.exit`` inside a job is a ``SystemExit``, which Hydra does not catch: it ended the sweep.)
    """
    root = tmp_path / "sweep"
    cmd = [*vds_train(), "-m", "env=maze_a", "algo.her.replay_k=-1,4", *FAST, "logger=none", "trainer.n_cycles=1"]
    cmd += [f"hydra/launcher={launcher}", f"hydra.sweep.dir={root}", "hydra.sweep.subdir=${hydra.job.num}"]
    if launcher == "parallel":
        cmd.append("hydra.launcher.n_jobs=2")
    out = run(cmd, offline_env(tmp_path / "env"), timeout=400, cwd=tmp_path)
    assert out.returncode == 1, (out.stdout[-3000:], out.stderr[-3000:])
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    assert "algo.her.replay_k=-1: set" in out.stderr or "algo.her.replay_k" in out.stderr
    assert not (root / "0" / "metrics.jsonl").exists()
    assert (root / "1" / "metrics.jsonl").is_file()  # the job after the failed one ran

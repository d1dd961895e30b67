"""``vds-reproduce``: one command trains (or resumes) a stage's sweeps and regenerates its results page."""

from __future__ import annotations

import json

import pytest

from vds_torchrl import reproduce
from vds_torchrl.registry import Registry

TINY_SWEEP = (
    "env=maze_a",
    "curriculum=uniform,vds_light",
    "seed=0,1",
    "debug=smoke",
    "algo.hidden=16",
    "env.max_episode_steps=5",
    "trainer.n_epochs=2",
    "curriculum.n_candidates=8",
    "viz.grid=6",
)


@pytest.fixture
def tiny_stage(monkeypatch):
    stages = Registry("stage", "stage")
    stages.register("tiny", reproduce.Stage("Tiny maze check", (TINY_SWEEP,), figures_every=1, notes=("A note.",)))
    monkeypatch.setattr(reproduce, "STAGES", stages)
    return stages


def _epochs(runs):
    return {
        p.parent.relative_to(runs).as_posix(): len(p.read_text().splitlines()) for p in runs.glob("**/metrics.jsonl")
    }


def test_unknown_stage_and_bad_jobs_fail_in_one_line(capsys):
    assert reproduce.main(["nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "choose one of curricula, mazes, fetch, backbones, ant" in err
    assert reproduce.main(["curricula", "--jobs", "0"]) == 2
    assert "--jobs must be >= 1" in capsys.readouterr().err


def test_no_train_without_runs_says_what_to_do(tmp_path, tiny_stage, capsys):
    assert reproduce.main(["tiny", "--no-train", "--results", str(tmp_path)]) == 2
    assert "run without --no-train first" in capsys.readouterr().err


def test_stage_trains_resumes_and_regenerates_its_page(tmp_path, tiny_stage):
    readme = tmp_path / "README.md"
    readme.write_text("# Measured results\n\nHand-written text stays.\n")
    args = ["tiny", "--jobs", "1", "--results", str(tmp_path), "--stats-reps", "20"]
    assert reproduce.main(args) == 0
    runs = tmp_path / "tiny" / "runs"
    epochs = _epochs(runs)
    assert epochs == {f"maze_a/{c}/seed={s}": 2 for c in ("uniform", "vds_light") for s in (0, 1)}
    summary = (tmp_path / "tiny" / "plots" / "summary.csv").read_text().splitlines()[0].split(",")
    assert {"iqm", "iqm_ci_low", "iqm_ci_high", "p_improvement"} <= set(summary)
    text = readme.read_text()
    for c in ("uniform", "vds_light"):  # seed 0's figures, linked where the run wrote them
        for e in (1, 2):
            link = f"tiny/runs/maze_a/{c}/seed=0/figures/goal_space_epoch{e:04d}.png"
            assert f"({link})" in text and (tmp_path / link).is_file()
    assert "Hand-written text stays." in text and "## Tiny maze check" in text and "A note." in text
    assert text.count("<!-- vds-reproduce:tiny -->") == 1 and "IQM" in text
    # a second call resumes: nothing is retrained, the block is replaced rather than appended
    assert reproduce.main(args) == 0
    assert _epochs(runs) == epochs
    assert readme.read_text().count("<!-- vds-reproduce:tiny -->") == 1
    # extending the budget continues every run from its checkpoint
    assert reproduce.main([*args, "--override", "trainer.n_epochs=3", "--no-train"]) == 0  # page only
    assert reproduce.main([*args, "--override", "trainer.n_epochs=3"]) == 0
    assert set(_epochs(runs).values()) == {3}
    first = json.loads((runs / "maze_a/uniform/seed=0/metrics.jsonl").read_text().splitlines()[0])
    assert first["epoch"] == 1  # the run's history was kept, not restarted


def test_override_replaces_the_sweeps_own_value(tmp_path):
    cmd = reproduce.train_command(("env=maze_a", "trainer.n_epochs=50"), tmp_path, 2, ["trainer.n_epochs=1"], 16)
    assert "trainer.n_epochs=1" in cmd and "trainer.n_epochs=50" not in cmd
    assert "resume=auto" in cmd and "hydra.launcher.n_jobs=2" in cmd and f"hydra.sweep.dir={tmp_path}" in cmd
    forced = reproduce.train_command(("trainer.n_epochs=50",), tmp_path, 1, ["++trainer.n_epochs=60"], 0)
    assert "++trainer.n_epochs=60" in forced and "trainer.n_epochs=50" not in forced  # Hydra would get both


def test_broken_markers_leave_the_readme_alone(tmp_path):
    readme = tmp_path / "README.md"
    text = "# R\n<!-- /vds-reproduce:s -->\nkept\n<!-- vds-reproduce:s -->\n"  # end before begin
    readme.write_text(text)
    with pytest.raises(ValueError, match="markers .* are broken"):
        reproduce.update_readme(readme, "s", "new")
    assert readme.read_text() == text
    readme.write_text("# R\n<!-- vds-reproduce:s -->\nold\n")  # no end marker
    with pytest.raises(ValueError, match="broken"):
        reproduce.update_readme(readme, "s", "new")


def test_a_failing_sweep_does_not_stop_the_others_and_is_listed(tmp_path, monkeypatch):
    stages = Registry("stage", "stage")
    bad = ("env=maze_a", "curriculum=uniform", "seed=0", "algo.batch_size=-1")  # fails validation at start
    stages.register(
        "two", reproduce.Stage("Two sweeps", (bad, TINY_SWEEP[:1] + ("curriculum=uniform", "seed=0") + TINY_SWEEP[3:]))
    )
    monkeypatch.setattr(reproduce, "STAGES", stages)
    status = reproduce.main(["two", "--jobs", "1", "--results", str(tmp_path), "--stats-reps", "20"])
    assert status == 1
    assert (tmp_path / "two" / "runs" / "maze_a" / "uniform" / "seed=0" / "metrics.jsonl").is_file()  # 2nd sweep ran
    text = (tmp_path / "README.md").read_text()
    assert "Sweeps that failed" in text and "algo.batch_size=-1" in text


def test_an_interrupted_sweep_stops_the_stage_before_its_page(tmp_path, monkeypatch, capsys):
    """SIGTERM/Ctrl-C stop a sweep with vds-train's status 3 (checkpoints written): the stage must not go on
    to its next sweep (it did, so a stopped stage kept training) nor redraw its page from half-made runs."""
    stages = Registry("stage", "stage")
    stages.register("two", reproduce.Stage("Two sweeps", (TINY_SWEEP, TINY_SWEEP)))
    monkeypatch.setattr(reproduce, "STAGES", stages)
    started = []
    monkeypatch.setattr(reproduce, "run_sweep", lambda cmd: started.append(cmd) or reproduce.INTERRUPTED)
    status = reproduce.main(["two", "--jobs", "1", "--results", str(tmp_path)])
    assert status == reproduce.INTERRUPTED and len(started) == 1
    assert not (tmp_path / "README.md").exists()
    assert "the same command resumes them" in capsys.readouterr().err


def test_override_replaces_the_launcher_too(tmp_path):
    cmd = reproduce.train_command(("env=maze_a",), tmp_path, 2, ["hydra/launcher=slurm"], 0)
    assert cmd.count("hydra/launcher=slurm") == 1 and "hydra/launcher=parallel" not in cmd


@pytest.mark.parametrize("stage", reproduce.STAGES.names())
def test_every_stage_sweep_parses_composes_and_validates(stage):
    """A typo in a stage (bad override syntax, unknown choice, out-of-range value) is caught here, not
    after hours of the stage's other sweeps: each sweep parses as Hydra overrides, and its first job
    (the first value of every comma list) composes and passes the start-of-run validation."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from vds_torchrl.config import compose_config
    from vds_torchrl.validation import validate_config

    parser = OverridesParser.create()
    for sweep in reproduce.STAGES[stage].sweeps:
        overrides = parser.parse_overrides(list(sweep))
        first_job = [
            f"{o.get_key_element()}={next(o.sweep_string_iterator()) if o.is_sweep_override() else o.get_value_element_as_str()}"
            for o in overrides
            if not o.key_or_group.startswith("hydra.")
        ]
        validate_config(compose_config(first_job))


def test_the_frontier_table_reads_each_runs_last_report(tmp_path):
    """One row per non-uniform run from its latest frontier JSON (not an earlier one), with the success of that
    epoch; the headline counts, per curriculum, the runs whose frontier mass exceeds the uniform share (runs
    without a frontier apart); rows group by curriculum and seeds sort as numbers."""
    nan = float("nan")
    for env, curriculum, seed, ratios in (
        ("maze_a", "vds_light", 10, [(0.5, 0.9), (1.4, 0.9)]),  # the last report (epoch 2) is what counts
        ("maze_a", "vds_light", 2, [(1.6, 0.9), (0.8, 0.9)]),
        ("maze_a", "vds_light", 3, [(nan, 0.9), (nan, 0.9)]),  # nothing solved: no frontier
        ("maze_a", "uniform", 0, [(1.0, 1.0), (1.0 + 1e-8, 1.0)]),  # uniform by construction: left out
        ("maze_b", "alp_gmm", 0, [(1.2, 0.9), (1.2, 0.9)]),  # another curriculum: counted apart from VDS
    ):
        run = tmp_path / "runs" / env / curriculum / f"seed={seed}"
        (run / "figures").mkdir(parents=True)
        rows = [{"epoch": e, "eval/success_rate": 0.25 * e} for e in (1, 2, 3)]  # epoch 3: no report yet
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        for epoch, (frontier, other) in enumerate(ratios, start=1):
            report = {"epoch": epoch, "grid": 25, "frontier_vs_uniform": frontier, "solved_share": 0.5}
            report |= {"deep_inside_vs_uniform": other, "just_outside_vs_uniform": other, "corr_p_q": nan}
            (run / "figures" / f"frontier_epoch{epoch:04d}.json").write_text(json.dumps(report))
    table = reproduce.frontier_table(tmp_path / "runs")
    assert "**alp_gmm: 1 of 1** (median 1.20), **vds_light: 1 of 2** (median 1.10) (+1 without a frontier)." in table
    rows = [line for line in table.splitlines() if line.startswith(("| alp_gmm", "| vds_light", "| uniform"))]
    assert rows == [
        "| alp_gmm / maze_b / 0 | 2 | 25 | 0.50 | 0.50 | 1.20 | 0.90 | 0.90 | nan |",
        "| vds_light / maze_a / 2 | 2 | 25 | 0.50 | 0.50 | 0.80 | 0.90 | 0.90 | nan |",
        "| vds_light / maze_a / 3 | 2 | 25 | 0.50 | 0.50 | nan | 0.90 | 0.90 | nan |",
        "| vds_light / maze_a / 10 | 2 | 25 | 0.50 | 0.50 | 1.40 | 0.90 | 0.90 | nan |",
    ]
    assert reproduce.frontier_table(tmp_path / "nothing") == ""


def test_finished_runs_get_one_final_evaluation_that_a_clone_keeps(tmp_path, monkeypatch):
    """A stage with ``final_eval_episodes`` evaluates each finished run once (a second call evaluates
    nothing), again at its new last epoch when extended (the old entry stays), never an unfinished
    run, and a clone without checkpoints keeps every entry and the page's table."""
    from vds_torchrl.trainers import evaluate

    stages = Registry("stage", "stage")
    sweep = tuple(o for o in TINY_SWEEP if not o.startswith(("seed=", "curriculum="))) + (
        "curriculum=uniform",
        "seed=0",
    )
    stages.register("ev", reproduce.Stage("Final evals", (sweep,), final_eval_episodes=3))
    monkeypatch.setattr(reproduce, "STAGES", stages)
    calls = []
    real = evaluate.evaluate_checkpoint
    monkeypatch.setattr(evaluate, "evaluate_checkpoint", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    args = ["ev", "--jobs", "1", "--results", str(tmp_path), "--stats-reps", "20"]
    assert reproduce.main(args) == 0
    out = tmp_path / "ev" / reproduce.FINAL_EVAL_FILE
    entries = json.loads(out.read_text())
    assert len(calls) == 1 and [(e["curriculum"], e["epoch"], e["episodes"]) for e in entries] == [
        ("uniform", 2, 4)  # 3 episodes asked, rounded up to whole rounds of the 2 envs
    ]
    assert entries[0]["checkpoint"] == "runs/maze_a/uniform/seed=0/checkpoint.pt"  # relative: a clone keeps it
    assert reproduce.main(args) == 0 and len(calls) == 1  # nothing new to evaluate
    # extended by one epoch: evaluated again at epoch 3, the epoch-2 entry kept
    assert reproduce.main([*args, "--override", "trainer.n_epochs=3"]) == 0 and len(calls) == 2
    assert sorted(e["epoch"] for e in json.loads(out.read_text())) == [2, 3]
    # unfinished (its config asks for 4 epochs): not evaluated, even without an entry for its last epoch
    config, kept = tmp_path / "ev/runs/maze_a/uniform/seed=0/.hydra/config.yaml", out.read_text()
    out.write_text(json.dumps(json.loads(kept)[:1]))
    config.write_text(config.read_text().replace("n_epochs: 3", "n_epochs: 4"))
    assert evaluate.evaluate_finished_runs(out.parent / "runs", out, 3) == [] and len(calls) == 2
    config.write_text(config.read_text().replace("n_epochs: 4", "n_epochs: 3"))
    assert evaluate.evaluate_finished_runs(out.parent / "runs", out, 3) == [] and len(calls) == 3  # finished again
    text = (tmp_path / "README.md").read_text()
    for ckpt in (tmp_path / "ev" / "runs").glob("**/checkpoint.pt"):  # a clean clone has no checkpoints
        ckpt.unlink()
    assert reproduce.main([*args, "--no-train"]) == 0 and len(calls) == 3
    assert len(json.loads(out.read_text())) == 2 and (tmp_path / "README.md").read_text() == text
    steps = {e["env_steps"] for e in json.loads(out.read_text()) if e["epoch"] == 3}.pop()  # the last epoch's
    assert f"| MazeA | HER | 1 | {steps} | 0: " in text  # the run's last evaluation, not its epoch-2 one


def test_the_final_eval_table_takes_each_runs_last_epoch(tmp_path):
    def entry(curriculum, seed, epoch, success, episodes=500, folder=None):
        folder = folder or curriculum
        return {
            "checkpoint": f"runs/fetch_push/{folder}/seed={seed}/checkpoint.pt",
            **{"env": "fetch_push", "curriculum": curriculum, "seed": seed, "epoch": epoch},
            **{"env_steps": 5000 * epoch, "episodes": episodes, "eval_seed": 0},
            **{"eval/success_rate": success, "eval/success_at_start": 0.066},
        }

    entries = [
        entry("uniform", 1, 100, 0.25),
        entry("uniform", 0, 50, 0.9),  # seed 0's older evaluation: replaced by its epoch 100
        entry("uniform", 0, 100, 0.5),
        entry("uniform", 2, 100, 0.1, episodes=20),  # fewer episodes than the stage asks: left out
        entry("vds_light", 0, 100, 1.0),
        entry("uniform", 0, 25, 0.8, folder="ddpg_her_fast_uniform"),  # the backbones layout
    ]
    path = tmp_path / "final_eval.json"
    path.write_text(json.dumps(entries))
    rows = [line for line in reproduce.final_eval_table(path, 500).splitlines() if line.startswith("| FetchPush")]
    assert rows == [
        "| FetchPush | VDS-light+HER | 1 | 500000 | 0: 1.000 | 1.000 | 0.066 |",
        "| FetchPush | HER | 2 | 500000 | 0: 0.500, 1: 0.250 | 0.375 | 0.066 |",
        "| FetchPush | ddpg_her_fast_uniform | 1 | 125000 | 0: 0.800 | 0.800 | 0.066 |",
    ]
    assert reproduce.final_eval_table(tmp_path / "none.json", 500) == ""


def test_a_broken_final_eval_file_stops_the_stage_in_one_line_and_is_kept(tmp_path, tiny_stage, capsys):
    broken = tmp_path / "tiny" / reproduce.FINAL_EVAL_FILE
    broken.parent.mkdir()
    broken.write_text('[{"checkpoint": "runs/a/b/seed=0/checkpoint.pt"')  # cut short
    assert reproduce.main(["tiny", "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "not a JSON list of vds-eval results; fix it or move it aside" in err
    assert broken.read_text().endswith('checkpoint.pt"') and not (tmp_path / "tiny" / "runs").exists()


def test_every_committed_run_keeps_a_copy_of_its_own_hydra_files():
    """``vds-reproduce`` restarts each run of a stage with ``resume=auto``, and Hydra rewrites a folder's ``.hydra``
    files at every start (with today's keys and paths); a committed run without its checkpoint is put back from
    ``.hydra/original`` only, so a run folder without that copy would lose the record of the config it was run with."""
    from pathlib import Path

    from vds_torchrl.run_folder import ORIGINAL_HYDRA

    results = Path(__file__).parents[2] / "docs" / "results"
    runs = [p.parent.parent for p in results.glob("**/.hydra/config.yaml")]  # .hydra/original/ is not matched
    missing = [
        run.relative_to(results).as_posix() for run in runs if not (run / ORIGINAL_HYDRA / "config.yaml").is_file()
    ]
    assert len(runs) > 100 and not missing, missing

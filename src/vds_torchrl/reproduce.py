"""``vds-reproduce <stage>``: run (or resume) one results stage, then regenerate its results page.

A stage (:mod:`vds_torchrl.stages`) is a fixed set of ``vds-train -m`` sweeps writing into
``docs/results/<stage>/runs``. One command:

1. runs every sweep with ``resume=auto``, so a second call continues each run from its
   checkpoint (finished runs print "nothing left to train" and cost nothing);
2. ``vds-plot``: curves with bands, ``summary.md``/``summary.csv`` with the rliable statistics
   and the performance profile in ``docs/results/<stage>/plots``;
3. links the goal-space figures of seed 0 of each (env, curriculum) at three points of
   training (first, median, last written) from the page, and tabulates every maze run's last
   frontier report (the Figure 4 claim, :func:`frontier_table`);
4. writes the stage's table between ``<!-- vds-reproduce:<stage> -->`` markers of
   ``docs/results/README.md`` (a new section at the end the first time).

``--no-train`` only regenerates the page from the runs on disk; ``--override k=v`` is passed to
every run and replaces the stage's own value of that key (a run whose checkpoint was made with
other settings is refused by ``resume=auto``). Overrides that change what runs learn belong in
another results root: ``--results /tmp/try --override trainer.n_epochs=2``. A sweep that fails does
not stop the others; the page is redrawn from what exists and the failures are listed. Compute is
summed from the runs' ``time/epoch_s`` (CPU-hours at one torch thread per run).

    vds-reproduce curricula [--jobs 2] [--no-train] [--override trainer.n_epochs=60]
    nox -s reproduce -- curricula
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import statistics
import subprocess
import sys
from pathlib import Path

from vds_torchrl.errors import ConfigError
from vds_torchrl.metrics_file import read_evaluations, read_metric_rows
from vds_torchrl.stages import STAGES, Stage
from vds_torchrl.viz.results import env_title, line_sort_key, method_name, task_sort_key


def train_command(sweep: tuple[str, ...], runs: Path, jobs: int, extra: list[str], figures_every: int) -> list[str]:
    """The ``vds-train -m`` command line of one sweep (resumes every run from its checkpoint).

    A key of ``extra`` replaces the sweep's own value of it (Hydra refuses a key given twice).
    """

    def key(override: str) -> str:  # ++trainer.n_epochs=60 replaces trainer.n_epochs=50
        return override.split("=", 1)[0].lstrip("+~")

    replaced = {key(o) for o in extra}
    kept = [o for o in sweep if key(o) not in replaced]
    cmd = [sys.executable, "-m", "vds_torchrl.cli", "-m", *kept]
    defaults = ["resume=auto", "trainer.progress_bar=false", f"viz.every={figures_every}", f"hydra.sweep.dir={runs}"]
    cmd += [o for o in defaults if key(o) not in replaced]
    if jobs > 1 and "hydra/launcher" not in replaced:
        cmd += ["hydra/launcher=parallel", f"hydra.launcher.n_jobs={jobs}"]
    return cmd + list(extra)


def pick_goal_figures(runs: Path, points: int = 3) -> list[Path]:
    """Seed 0's goal-space figures of every (env, curriculum): first, median and last written.

    The page links them where the run wrote them (no copies: the run folders are committed anyway).
    """
    picked = []
    for seed_dir in sorted(runs.glob("*/*/seed=0")):
        figures = sorted((seed_dir / "figures").glob("goal_space_epoch*.png"))
        if figures:
            picks = sorted({0, (len(figures) - 1) // 2, len(figures) - 1})[:points]
            picked += [figures[i] for i in picks]
    return picked


def cpu_hours(runs: Path) -> float:
    """Sum of every run's epoch wall times (one thread each: CPU-hours)."""
    total = 0.0
    for metrics in runs.glob("**/metrics.jsonl"):
        total += sum(float(row.get("time/epoch_s", 0.0)) for row in read_metric_rows(metrics))
    return total / 3600.0


#: the columns of :func:`frontier_table`: (heading, key of ``frontier_epochNNNN.json``)
FRONTIER_COLUMNS = (
    ("solved share", "solved_share"),
    ("frontier / uniform", "frontier_vs_uniform"),
    ("deep inside / uniform", "deep_inside_vs_uniform"),
    ("just outside / uniform", "just_outside_vs_uniform"),
    ("corr(p, mean Q)", "corr_p_q"),
)
#: a ratio this close to 1 is uniform goals' own (float error of the maps' normalisation)
UNIFORM_TOLERANCE = 1e-6


def frontier_table(runs: Path) -> str:
    """The Figure 4 claim per run: each run's last ``frontier_epochNNNN.json`` (written with its
    goal-space figures), as a Markdown table grouped by curriculum, and per curriculum the count of
    the runs that favour the frontier (the claim is VDS's: other curricula are counted apart).

    Runs whose goals put exactly their share everywhere (uniform goals, by construction) are left
    out; a run without a frontier (nothing or everything solved) is listed but not counted.
    """

    def order(seed_dir: Path) -> tuple:
        return seed_dir.parent.name, seed_dir.parents[1].name, int(seed_dir.name.removeprefix("seed=") or 0)

    rows, frontiers = [], {}  # curriculum -> its runs' frontier ratios (NaN: the run has no frontier)
    for seed_dir in sorted(runs.glob("*/*/seed=*[0-9]"), key=order):
        reports = sorted((seed_dir / "figures").glob("frontier_epoch*.json"))
        if not reports:
            continue
        report = json.loads(reports[-1].read_text())
        values = {key: float(report.get(key, math.nan)) for _, key in FRONTIER_COLUMNS}
        if all(abs(v - 1.0) < UNIFORM_TOLERANCE for key, v in values.items() if key.endswith("_vs_uniform")):
            continue
        success = {r.get("epoch"): r["eval/success_rate"] for r in read_metric_rows(seed_dir / "metrics.jsonl")}
        final = success.get(report.get("epoch"))
        curriculum = seed_dir.parent.name
        frontiers.setdefault(curriculum, []).append(values["frontier_vs_uniform"])
        name = f"{curriculum} / {seed_dir.parents[1].name} / {seed_dir.name.removeprefix('seed=')}"
        cells = [name, report.get("epoch", "-"), report.get("grid", "-"), "-" if final is None else f"{final:.2f}"]
        rows.append("| " + " | ".join(map(str, cells + [f"{v:.2f}" for v in values.values()])) + " |")
    if not rows:
        return ""
    counts = []
    for curriculum, all_ratios in frontiers.items():
        ratios = [r for r in all_ratios if math.isfinite(r)]
        favour = sum(r > 1.0 + UNIFORM_TOLERANCE for r in ratios)
        count = f"**{curriculum}: {favour} of {len(ratios)}**"
        count += f" (median {statistics.median(ratios):.2f})" if ratios else ""
        missing = len(all_ratios) - len(ratios)
        count += f" (+{missing} without a frontier)" if missing else ""
        counts.append(count)
    heading = "| curriculum / env / seed | epoch | grid | success at that epoch | "
    lines = [
        "Goals at the frontier of the solved region (Figure 4), from each run's last `figures/frontier_epochNNNN.json`: "
        "the curriculum's probability mass per region over that region's share of the free goals (1.00 = uniform). "
        "Runs that put more than their uniform share on the frontier, per curriculum (median frontier ratio; "
        "a run without a frontier has nothing or everything solved): " + ", ".join(counts) + ".",
        "",
        heading + " | ".join(h for h, _ in FRONTIER_COLUMNS) + " |",
        "|" + "---|" * (4 + len(FRONTIER_COLUMNS)),
        *rows,
    ]
    return "\n".join(lines)


#: a stage's final evaluations (:func:`vds_torchrl.trainers.evaluate.evaluate_finished_runs`), in its folder
FINAL_EVAL_FILE = "final_eval.json"


def final_eval_table(path: Path, episodes: int) -> str:
    """The stage's final policies on the same uniform goals (``final_eval.json``), one row per task and method.

    Each run counts once, at the last epoch it was evaluated at; entries with fewer episodes are left out.
    """
    latest: dict[str, dict] = {}  # checkpoint -> its entry at the highest epoch
    for e in read_evaluations(path):
        if e["episodes"] >= episodes and e["epoch"] >= latest.get(e["checkpoint"], {"epoch": -1})["epoch"]:
            latest[e["checkpoint"]] = e
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in latest.values():
        folder = Path(e["checkpoint"]).parts[-3]  # runs/<env>/<folder>/seed=<n>/checkpoint.pt
        same = folder == e["curriculum"]  # the fetch layout; backbones name the folder <algo>_<curriculum>
        label = method_name(e["curriculum"], e.get("her", True)) if same else folder
        groups.setdefault((e["env"], label), []).append(e)
    if not groups:
        return ""
    lines = [
        f"Final policies on {episodes} uniform goals per run (`vds-eval --episodes {episodes} --seed 0`: the same "
        "goals for every run, at each finished run's last epoch; `final_eval.json`). Met at start: the share of "
        "goals met before any action (the do-nothing floor).",
        "",
        "| task | method | seeds | env steps | success per seed | mean | met at start |",
        "|---|---|---|---|---|---|---|",
    ]
    for (env, label), runs in sorted(groups.items(), key=lambda kv: (task_sort_key(kv[0][0]), line_sort_key(kv[0][1]))):
        runs.sort(key=lambda e: e["seed"])
        steps = sorted({e["env_steps"] for e in runs})
        per_seed = ", ".join(f"{e['seed']}: {e['eval/success_rate']:.3f}" for e in runs)
        mean = statistics.fmean(e["eval/success_rate"] for e in runs)
        floor = statistics.fmean(e["eval/success_at_start"] for e in runs)
        cells = [env_title(env), label, len(runs), str(steps[0]) if len(steps) == 1 else f"{steps[0]}-{steps[-1]}"]
        lines.append("| " + " | ".join(map(str, [*cells, per_seed, f"{mean:.3f}", f"{floor:.3f}"])) + " |")
    return "\n".join(lines)


def update_readme(readme: Path, stage: str, section: str) -> None:
    """Replace the stage's marked block of ``readme`` (append a new section if it has none).

    Raises:
        ValueError: the markers are broken (one missing, out of order, or repeated): the file is left as it is.
    """
    begin, end = f"<!-- vds-reproduce:{stage} -->", f"<!-- /vds-reproduce:{stage} -->"
    block = f"{begin}\n{section.strip()}\n{end}"
    text = readme.read_text() if readme.exists() else "# Measured results\n"
    counts = (text.count(begin), text.count(end))
    if counts == (1, 1) and text.index(begin) < text.index(end):
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    elif counts == (0, 0):
        text = text.rstrip() + "\n\n" + block + "\n"
    else:
        raise ValueError(f"{readme}: the markers {begin} ... {end} are broken (one each, in order); fix them by hand")
    readme.parent.mkdir(parents=True, exist_ok=True)
    readme.write_text(text)


def section_text(stage: str, spec: Stage, plots: Path, figures: list[Path], hours: float, root: Path) -> str:
    """The README section of a stage: title, command, notes, compute, the summary table, figure links."""
    summary = (plots / "summary.md").read_text().strip() if (plots / "summary.md").exists() else "(no runs yet)"
    lines = [f"## {spec.title}", "", f"Regenerate: `vds-reproduce {stage}` (results in `{stage}/`).", ""]
    lines += [*spec.notes, f"Compute so far: {hours:.1f} CPU-hours (sum of epoch wall times).", "", summary, ""]
    frontier = frontier_table(plots.parent / "runs")
    lines += [frontier, ""] if frontier else []
    final = (
        final_eval_table(plots.parent / FINAL_EVAL_FILE, spec.final_eval_episodes) if spec.final_eval_episodes else ""
    )
    lines += [final, ""] if final else []
    curves = sorted(p.relative_to(root).as_posix() for p in plots.glob("*.png"))
    lines += [f"![{Path(c).stem}]({c})" for c in curves]
    if figures:
        # e.g. [maze_a/mega epoch0016](curricula/runs/maze_a/mega/seed=0/figures/goal_space_epoch0016.png)
        name = "{}/{} {}".format
        links = [
            f"[{name(p.parents[3].name, p.parents[2].name, p.stem.removeprefix('goal_space_'))}]"
            f"({p.relative_to(root).as_posix()})"
            for p in figures
        ]
        lines += ["", "Goal-space figures (seed 0): " + ", ".join(links)]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vds-reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("stage", help=f"results stage: one of {', '.join(STAGES.names())}")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2: one per core)")
    p.add_argument("--no-train", action="store_true", help="only regenerate the page from the runs on disk")
    p.add_argument(
        "--no-eval", action="store_true", help="skip the final evaluation of finished runs that have none yet"
    )
    p.add_argument("--override", action="append", default=[], help="vds-train override for every run (repeatable)")
    p.add_argument("--results", type=Path, default=Path("docs/results"), help="results root (default docs/results)")
    p.add_argument("--stats-reps", type=int, default=2000, help="bootstrap resamples of the statistics")
    return p


#: vds-train's exit status when SIGINT/SIGTERM stopped it (checkpoints written; the same command resumes)
INTERRUPTED = 3


def run_sweep(cmd: list[str]) -> int:
    """Run one sweep to its end; a SIGTERM to ``vds-reproduce`` is passed on to the sweep (which then
    checkpoints and stops) instead of orphaning it, and Ctrl-C waits for the sweep's own clean stop."""
    proc = subprocess.Popen(cmd)
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: proc.send_signal(signum))
    try:
        while True:
            try:
                return proc.wait()
            except KeyboardInterrupt:  # the terminal sent SIGINT to the sweep too: let it checkpoint
                continue
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``vds-reproduce``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        spec = STAGES[args.stage]
    except ConfigError as e:
        print(f"vds-reproduce: error: {e}", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"vds-reproduce: error: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    out = args.results / args.stage
    runs, plots = out / "runs", out / "plots"
    try:
        read_evaluations(out / FINAL_EVAL_FILE)  # a broken file stops the stage before anything runs
    except ValueError as e:
        print(f"vds-reproduce: error: {e}", file=sys.stderr)
        return 2
    failed = []
    if not args.no_train:
        for sweep in spec.sweeps:  # every sweep, whatever the others do: one diverging run blocks nothing
            cmd = train_command(sweep, runs, args.jobs, args.override, spec.figures_every)
            print("vds-reproduce:", " ".join(cmd[2:]), flush=True)
            status = run_sweep(cmd)
            if status == INTERRUPTED or status < 0:  # stopped by a signal: no later sweep, no half-made page
                print(
                    f"vds-reproduce: stopped (status {status}); the runs' checkpoints are written and the same "
                    "command resumes them; the page is left as it was",
                    file=sys.stderr,
                    flush=True,
                )
                return INTERRUPTED
            if status != 0:
                failed.append(" ".join(sweep))
    if not runs.exists():
        print(f"vds-reproduce: error: no runs in {runs}; run without --no-train first", file=sys.stderr)
        return 2
    if spec.final_eval_episodes and not args.no_eval:
        from vds_torchrl.trainers.evaluate import evaluate_finished_runs  # torch: not needed to redraw a page

        for failure in evaluate_finished_runs(runs, out / FINAL_EVAL_FILE, spec.final_eval_episodes):
            print(f"vds-reproduce: final evaluation failed: {failure}", file=sys.stderr, flush=True)
    from vds_torchrl.viz.plot_results import main as plot_main

    for sweep in failed:  # said before plotting, so that a failed plot does not hide them
        print(f"vds-reproduce: sweep failed (see its runs' cli.log): {sweep}", file=sys.stderr, flush=True)
    status = plot_main([str(runs), "--out", str(plots), "--stats-reps", str(args.stats_reps), *spec.plot_args])
    if status != 0:
        return status
    figures = pick_goal_figures(runs)
    readme = args.results / "README.md"
    section = section_text(args.stage, spec, plots, figures, cpu_hours(runs), args.results)
    if failed:
        section += (
            "\n\nSweeps that failed in the last call (their runs' logs: `runs/<env>/<curriculum>/seed=<n>/cli.log`): "
        )
        section += "; ".join(f"`{f}`" for f in failed)
    try:
        update_readme(readme, args.stage, section)
    except ValueError as e:
        print(f"vds-reproduce: error: {e}", file=sys.stderr)
        return 2
    print(f"vds-reproduce: updated {readme} and {out}")
    if failed:
        print(
            f"vds-reproduce: error: {len(failed)} sweep(s) of stage {args.stage} failed (listed in the page)",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

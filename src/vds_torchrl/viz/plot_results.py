"""``vds-plot``: learning curves and summary tables of a sweep, from its local files only.

Reads every run folder below the given sweep folder(s) (a folder with ``metrics.jsonl``;
``.hydra/config.yaml`` and ``.hydra/overrides.yaml`` give env, curriculum, HER flag, seed and
the swept overrides), aggregates the runs of one env and one method over seeds and writes,
into ``--out`` (default ``<first sweep>/plots``):

* ``eval_success_rate.png`` / ``.pdf``: the paper's Figure 3 style, ``eval/success_rate``
  against ``env_steps``, mean over seeds with a 95 % bootstrap confidence band, one panel
  per env, one line per method (curriculum x HER, plus any other swept override);
* ``summary.csv`` / ``summary.md``: per env x method the seed count, final success (with its
  bootstrap CI), the normalised area under the mean curve and the env steps at which the
  mean curve first reaches 0.5 and 0.9;
* ``curves.csv``: the plotted mean and band, point by point;
* with the statistics (default; ``--no-stats`` skips them, ``--stats-reps`` sets their
  bootstrap): ``summary.*`` gain, for final success and (``auc_`` prefix) the AUC, the
  interquartile mean and the mean with 95 % stratified-bootstrap CIs and the probability of
  improvement P(VDS > X) with its CI (columns :data:`~vds_torchrl.viz.statistics.STAT_FIELDS`),
  plus ``aggregate`` rows over the tasks; ``performance_profile.png`` / ``.pdf``: rliable's
  performance profile of final success.

The loading, the aggregation over seeds and the summary numbers, with their definitions,
are :mod:`vds_torchrl.viz.results`, the rliable statistics :mod:`vds_torchrl.viz.statistics`;
this module draws the figure, writes the tables and is the command line.

No wandb, no torch: it runs anywhere the sweep folder is, e.g. on a login node.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from vds_torchrl.viz.results import (
    METHOD_NAMES,
    METHOD_ORDER,
    Curve,
    Run,
    aggregate,
    area_under_curve,
    assign_lines,
    bootstrap_band,
    env_title,
    find_run_dirs,
    line_sort_key,
    load_run,
    method_name,
    read_curve,
    single_seed_notes,
    steps_column,
    steps_to,
    summary_rows,
    task_sort_key,
    trailing_mean,
    unequal_budget_notes,
)
from vds_torchrl.viz.statistics import (
    AGGREGATE,
    Statistics,
    compute_statistics,
    performance_profile_figure,
    save_figure,
    scores_from_curves,
    with_statistics,
)

__all__ = [
    "METHOD_COLORS",
    "METHOD_NAMES",
    "METHOD_ORDER",
    "Curve",
    "Run",
    "aggregate",
    "area_under_curve",
    "assign_lines",
    "bootstrap_band",
    "build_parser",
    "env_title",
    "find_run_dirs",
    "line_sort_key",
    "load_run",
    "main",
    "markdown_table",
    "method_name",
    "plot_curves",
    "read_curve",
    "steps_to",
    "summary_rows",
    "task_sort_key",
    "trailing_mean",
    "write_tables",
]

# one colour per method, the same in every figure (the curriculum zoo included)
METHOD_COLORS = {
    "VDS+HER": "tab:red",
    "VDS-light+HER": "tab:pink",
    "HER": "tab:blue",
    "VDS": "tab:orange",
    "DDPG": "tab:green",
    "ALP-GMM+HER": "tab:purple",
    "Covar-GMM+HER": "tab:brown",
    "RIAC+HER": "tab:olive",
    "GoalGAN+HER": "tab:cyan",
    "MEGA+HER": "tab:gray",
    "OMEGA+HER": "black",
}


# ---------------------------------------------------------------------------- outputs
def write_tables(
    rows: list[dict],
    curves: list[Curve],
    out_dir: Path,
    thresholds: tuple[float, ...],
    metric: str,
    ci: float,
    smooth: int = 1,
    stats: Statistics | None = None,
    max_steps: int | None = None,
) -> list[Path]:
    """``summary.csv``, ``summary.md`` and ``curves.csv``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "summary.csv", out_dir / "summary.md", out_dir / "curves.csv"]
    fields = list(rows[0]) if rows else ["env", "method"]
    with paths[0].open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    paths[1].write_text(markdown_table(rows, thresholds, metric, ci, smooth, stats, max_steps))
    with paths[2].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env", "method", "env_steps", "mean", "ci_low", "ci_high", "n_runs"])
        for c in curves:
            for s, m, lo, hi in zip(c.steps, c.mean, c.low, c.high, strict=True):
                w.writerow([c.env, c.line, int(s), float(m), float(lo), float(hi), len(c.runs)])
    return paths


def markdown_table(
    rows: list[dict],
    thresholds: tuple[float, ...],
    metric: str = "eval/success_rate",
    ci: float = 95.0,
    smooth: int = 1,
    stats: Statistics | None = None,
    max_steps: int | None = None,
) -> str:
    """The summary as a GitHub markdown table; with ``stats`` (rows from ``with_statistics``), their columns too."""
    head = ["task", "method", "seeds", f"final {metric} [{ci:g}% CI]", "AUC", *(f"steps to {t:g}" for t in thresholds)]
    ref = stats.reference if stats is not None else None
    if stats is not None:
        head += ["IQM final", "IQM AUC"] + ([f"P({ref} > X) final", f"P({ref} > X) AUC"] if ref else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for r in rows:
        agg = r["task"] == AGGREGATE
        # an aggregate's final CI is the stratified bootstrap of the mean over tasks; it has no steps to x
        low, high = (r["mean_ci_low"], r["mean_ci_high"]) if agg else (r["final_ci_low"], r["final_ci_high"])
        cells = [
            r["task"],
            r["method"],
            str(r["seeds"]),
            f"{r['final_success']:.3f} [{low:.3f}, {high:.3f}]",
            f"{r['auc']:.3f}",
        ]
        cells += ["" if agg else "—" if r[steps_column(t)] is None else f"{r[steps_column(t)]:,}" for t in thresholds]
        if stats is not None:
            keys = ["iqm", "auc_iqm"] + (["p_improvement", "auc_p_improvement"] if ref else [])
            cells += [_estimate_cell(r, k) for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    notes = [
        "final: the mean over seeds at the last common env_steps; AUC: trapezoid area of the mean curve over "
        "env_steps divided by the step range; steps to x: first env_steps where the mean curve is >= x "
        "(— : never)."
    ]
    if max_steps is not None:
        notes.append(f"Curves cut at {max_steps:,} env_steps (--max-steps): later evaluations are not used.")
    if smooth > 1:
        notes.append(f"Each run's curve is a trailing mean over {smooth} evaluations before seeds are aggregated.")
    notes += unequal_budget_notes(rows) + single_seed_notes(rows)
    if stats is not None:
        notes.append(
            f"IQM: interquartile mean (25% trimmed) of the runs' final success / AUC; [{ci:g}% stratified-bootstrap "
            "CI] (rliable, runs resampled within tasks); "
            + (
                f"P({ref} > X): probability that a run of {ref} beats a run of X on a task, averaged over tasks; "
                if ref
                else ""
            )
            + f"{AGGREGATE}: per method run on two or more tasks, one score matrix [seeds, tasks] over them"
            + (" (P: over the tasks both methods were run on, when they share two or more)." if ref else ".")
        )
        notes += [f"{n[0].upper()}{n[1:]}." for n in stats.notes]
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"


def _estimate_cell(row: dict, key: str) -> str:
    """``0.52 [0.41, 0.63]``: the estimate and its CI; empty where there is none (the reference's own P)."""
    if row.get(key) is None:
        return ""
    return f"{row[key]:.2f} [{row[key + '_ci_low']:.2f}, {row[key + '_ci_high']:.2f}]"


def plot_curves(
    curves: list[Curve],
    out_base: Path,
    metric: str = "eval/success_rate",
    x: str = "env_steps",
    formats: tuple[str, ...] = ("png", "pdf"),
    ci: float = 95.0,
) -> list[Path]:
    """Figure 3 style: one panel per env, one line (mean) and band (CI) per method; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on clusters and CI
    import matplotlib.pyplot as plt

    envs = list(dict.fromkeys(c.env for c in curves))
    ncols = min(4, len(envs))
    nrows = math.ceil(len(envs) / ncols)
    # at least 6.5 inches wide so the title fits when there are only one or two panels
    width = max(6.5, 4.0 * ncols)
    n_lines = len({c.line for c in curves})
    entry_in = max(2.0, 0.6 + 0.075 * max(len(c.line) for c in curves))  # inches per legend entry at 10 pt
    legend_cols = max(1, min(n_lines, int(width / entry_in)))  # long names wrap to more rows, not off the page
    legend_h = 0.25 + 0.25 * math.ceil(n_lines / legend_cols)  # inches kept free under the panels
    height = 3.1 * nrows + legend_h
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height), squeeze=False)
    extra_colors = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 10)
    colors: dict[str, str] = {}
    handles: dict[str, object] = {}
    rate_like = all(np.all((c.per_run >= 0) & (c.per_run <= 1)) for c in curves)
    for i, env in enumerate(envs):
        ax = axes[i // ncols][i % ncols]
        panel = [c for c in curves if c.env == env]
        for c in panel:
            if c.line not in colors:
                head = c.line.split(" ", 1)[0]
                colors[c.line] = METHOD_COLORS[head] if c.line == head and head in METHOD_COLORS else next(extra_colors)
            (h,) = ax.plot(c.steps, c.mean, color=colors[c.line], lw=1.8, label=c.line)
            ax.fill_between(c.steps, c.low, c.high, color=colors[c.line], alpha=0.2, lw=0)
            handles.setdefault(c.line, h)
        counts = sorted({len(c.runs) for c in panel})
        n = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
        ax.set_title(f"{panel[0].env_title} ({n} seed{'s' if counts[-1] > 1 else ''})", fontsize=10)
        if rate_like:
            ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
        if i // ncols == nrows - 1 or i + ncols >= len(envs):
            ax.set_xlabel(x.replace("_", " "))
        if i % ncols == 0:
            ax.set_ylabel(metric)
    for j in range(len(envs), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    labels = sorted(handles, key=line_sort_key)
    fig.legend(
        [handles[k] for k in labels],
        labels,
        loc="lower center",
        ncol=legend_cols,
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(f"{metric} (mean, {ci:g}% bootstrap CI over seeds)", fontsize=11)
    fig.tight_layout(rect=(0, legend_h / height, 1, 1 - 0.3 / height))
    return save_figure(fig, out_base, formats)


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vds-plot",
        description="Learning curves (mean and bootstrap CI over seeds) and summary tables of vds-train sweeps, "
        "from the run folders' metrics.jsonl and .hydra/ files (no wandb needed).",
    )
    p.add_argument("sweeps", nargs="+", type=Path, help="sweep folder(s) (e.g. multirun/<date>/<time>) or run folders")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <first sweep>/plots)")
    p.add_argument("--metric", default="eval/success_rate", help="y-axis metric (default: eval/success_rate)")
    p.add_argument("--x", default="env_steps", help="x-axis metric (default: env_steps)")
    p.add_argument(
        "--line",
        action="append",
        default=None,
        metavar="KEY",
        help="config key that defines the lines (repeatable, e.g. --line curriculum.disagreement); "
        "default: method (curriculum x HER) plus the swept overrides that differ",
    )
    p.add_argument("--thresholds", type=float, nargs="+", default=[0.5, 0.9], help="steps-to-threshold columns")
    p.add_argument("--ci", type=float, default=95.0, help="confidence level of the band, percent (default: 95)")
    p.add_argument("--n-boot", type=int, default=2000, help="bootstrap resamples (default: 2000)")
    p.add_argument("--boot-seed", type=int, default=0, help="seed of the bootstrap (default: 0)")
    p.add_argument("--formats", nargs="+", default=["png", "pdf"], help="figure formats (default: png pdf)")
    p.add_argument(
        "--stats-reps",
        type=int,
        default=2000,
        metavar="N",
        help="stratified-bootstrap resamples of the rliable statistics (IQM, P(improvement), profile; default: 2000)",
    )
    p.add_argument(
        "--reference",
        default=None,
        metavar="METHOD",
        help="method of P(METHOD > X): a line label (VDS+HER) or a curriculum (vds); default: vds, else vds_light",
    )
    p.add_argument(
        "--no-stats",
        action="store_true",
        help="skip the rliable statistics: no IQM / P(improvement) columns, no aggregate rows, no profile",
    )
    p.add_argument("--max-steps", type=int, metavar="X", help="drop evaluations past X (a budget some runs went past)")
    p.add_argument(
        "--smooth",
        type=int,
        default=1,
        metavar="K",
        help="trailing mean over K evaluations of each run before aggregating (default: 1, none)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``vds-plot``; returns the exit status (2: nothing to plot)."""
    args = build_parser().parse_args(argv)
    for root in args.sweeps:
        if not root.exists():
            print(f"vds-plot: {root} does not exist", file=sys.stderr)
            return 2
    run_dirs = find_run_dirs(args.sweeps)
    runs = [r for r in (load_run(d, args.x, args.metric) for d in run_dirs) if r is not None]
    if not runs:
        print(
            f"vds-plot: no run folder with {args.metric!r} in its metrics.jsonl under "
            f"{', '.join(map(str, args.sweeps))}",
            file=sys.stderr,
        )
        return 2
    for flag, value in (("--smooth", args.smooth), ("--stats-reps", args.stats_reps), ("--max-steps", args.max_steps)):
        if value is not None and value < 1:
            print(f"vds-plot: {flag} must be >= 1, got {value}", file=sys.stderr)
            return 2
    if args.max_steps is not None:
        for run in runs:
            keep = run.steps <= args.max_steps
            run.steps, run.values = run.steps[keep], run.values[keep]
        runs = [r for r in runs if len(r.steps)]  # a run that starts past --max-steps has nothing left
    for run in runs:
        run.values = trailing_mean(run.values, args.smooth)
    assign_lines(runs, args.line)
    curves = aggregate(runs, n_boot=args.n_boot, ci=args.ci, seed=args.boot_seed)
    if not curves:
        print("vds-plot: no group of runs could be aligned on common env_steps", file=sys.stderr)
        return 2
    for c in curves:
        for note in c.notes:
            print(f"vds-plot: {c.env_title} / {c.line}: {note}", file=sys.stderr)
    out_dir = args.out or (args.sweeps[0] / "plots")
    thresholds = tuple(args.thresholds)
    rows = summary_rows(curves, thresholds)
    written = plot_curves(
        curves, out_dir / args.metric.replace("/", "_"), args.metric, args.x, tuple(args.formats), args.ci
    )
    stats = None
    if not args.no_stats:
        scores = scores_from_curves(curves)
        titles = {c.env: c.env_title for c in curves}
        try:
            stats = compute_statistics(scores, args.reference, args.stats_reps, args.ci, args.boot_seed, titles)
        except (ImportError, ValueError) as e:  # rliable missing, unknown --reference
            print(f"vds-plot: {e}", file=sys.stderr)
            return 2
        rows = with_statistics(rows, stats)
        written += performance_profile_figure(
            scores,
            out_dir / "performance_profile",
            tuple(args.formats),
            METHOD_COLORS,
            args.stats_reps,
            args.ci,
            args.boot_seed,
            args.metric,
        )
    written += write_tables(rows, curves, out_dir, thresholds, args.metric, args.ci, args.smooth, stats, args.max_steps)
    print(f"vds-plot: {len(runs)} runs, {len(curves)} curves in {len({c.env for c in curves})} panels")
    print(markdown_table(rows, thresholds, args.metric, args.ci, args.smooth, stats, args.max_steps))
    for path in written:
        print(f"vds-plot: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

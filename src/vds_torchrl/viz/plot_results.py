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
* ``curves.csv``: the plotted mean and band, point by point.

Definitions (so that the tables can be checked by hand): the runs of a group are aligned on
the ``env_steps`` values present in all of them; the mean curve is the per-step mean over
runs; final success is its last value; AUC is ``trapezoid(mean, steps) / (steps[-1] -
steps[0])`` (the value itself for a single point); steps-to-threshold is the first
``env_steps`` whose mean is ``>= threshold``, empty if none. The band is the percentile
bootstrap over runs (``--n-boot`` resamples, fixed ``--boot-seed``).

No wandb, no torch: it runs anywhere the sweep folder is, e.g. on a login node.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# paper names of the methods: (curriculum, HER enabled) -> label
METHOD_NAMES = {("vds", True): "VDS+HER", ("uniform", True): "HER", ("vds", False): "VDS", ("uniform", False): "DDPG"}
METHOD_ORDER = ("VDS+HER", "HER", "VDS", "DDPG")
METHOD_COLORS = {"VDS+HER": "tab:red", "HER": "tab:blue", "VDS": "tab:orange", "DDPG": "tab:green"}
# panel order of Figure 3: the Fetch tasks, the Hand tasks, then the mazes (unknown tasks last, by name)
TASK_ORDER = (
    "FetchReach",
    "FetchPush",
    "FetchPickAndPlace",
    "FetchSlide",
    "HandReach",
    "HandManipulateBlock",
    "HandManipulateBlockRotateParallel",
    "HandManipulateBlockRotateXYZ",
    "HandManipulateBlockRotateZ",
    "HandManipulateEgg",
    "HandManipulateEggRotate",
    "HandManipulatePen",
    "HandManipulatePenRotate",
    "MazeA",
    "MazeB",
    "MazeC",
)
# overrides that never define a line: the panel, the seed, the method's own parts and bookkeeping
IGNORED_OVERRIDES = {
    "seed",
    "env",
    "experiment",
    "debug",
    "logger",
    "curriculum",
    "algo",
    "algo.her.enabled",
    "curriculum.name",
    "device",
    "trainer.progress_bar",
    "trainer.num_threads",
    "trainer.checkpoint_every",
}
# viz.*: figures restore every RNG stream they touch, so they cannot change a curve
IGNORED_PREFIXES = ("hydra.", "hydra/", "logger.", "env.", "viz.")


@dataclass
class Run:
    """One run folder: its identity (from the Hydra files) and its learning curve."""

    path: Path
    env: str
    env_id: str | None
    curriculum: str
    her: bool
    seed: int | None
    overrides: dict[str, str]
    steps: np.ndarray
    values: np.ndarray
    line: str = ""  # label of the line the run belongs to (set by assign_lines)


@dataclass
class Curve:
    """The runs of one env x line aggregated on their common ``env_steps``."""

    env: str
    env_title: str
    line: str
    curriculum: str
    her: bool
    runs: list[Run]
    steps: np.ndarray
    per_run: np.ndarray  # [runs, steps]
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def seeds(self) -> list:
        return [r.seed for r in self.runs]


# ---------------------------------------------------------------------------- reading
def find_run_dirs(roots: list[Path]) -> list[Path]:
    """Every folder under ``roots`` that holds a ``metrics.jsonl`` (wandb's own folders excluded)."""
    found = set()
    for root in roots:
        root = Path(root)
        candidates = [root / "metrics.jsonl"] if (root / "metrics.jsonl").is_file() else []
        candidates += list(root.rglob("metrics.jsonl"))
        for path in candidates:
            if "wandb" not in path.relative_to(root).parts[:-1]:
                found.add(path.parent)
    return sorted(found)


def read_curve(jsonl: Path, x: str, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of ``metric`` against ``x``; a repeated step keeps its last value (appended reruns)."""
    points: dict[float, float] = {}
    with Path(jsonl).open() as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a run that is still writing or was killed
            xv, yv = row.get(x), row.get(metric)
            if isinstance(xv, (int, float)) and isinstance(yv, (int, float)) and math.isfinite(yv):
                points[float(xv)] = float(yv)
    steps = np.array(sorted(points), dtype=float)
    return steps, np.array([points[s] for s in steps], dtype=float)


def _select(cfg, key: str):
    from omegaconf import OmegaConf

    return OmegaConf.select(cfg, key, default=None, throw_on_resolution_failure=False)


def _parse_overrides(path: Path) -> dict[str, str]:
    if not path.is_file():
        return {}
    from omegaconf import OmegaConf

    out = {}
    for item in OmegaConf.to_container(OmegaConf.load(path)) or []:
        key, sep, value = str(item).partition("=")
        if sep:
            out[key.lstrip("+~")] = value
    return out


def load_run(run_dir: Path, x: str = "env_steps", metric: str = "eval/success_rate") -> Run | None:
    """Read one run folder; ``None`` (with a note on stderr) when it has no point of ``metric``."""
    from omegaconf import OmegaConf

    run_dir = Path(run_dir)
    steps, values = read_curve(run_dir / "metrics.jsonl", x, metric)
    if len(steps) == 0:
        print(f"vds-plot: skipping {run_dir}: no {metric!r} against {x!r} in metrics.jsonl", file=sys.stderr)
        return None
    cfg_path = run_dir / ".hydra" / "config.yaml"
    if cfg_path.is_file():
        cfg = OmegaConf.load(cfg_path)
        env, env_id = _select(cfg, "env.name"), _select(cfg, "env.id")
        curriculum, her, seed = _select(cfg, "curriculum.name"), _select(cfg, "algo.her.enabled"), _select(cfg, "seed")
    else:
        # no Hydra files (copied metrics only): fall back on the sweep layout <env>/<curriculum>/seed=<n>
        parts = run_dir.parts
        env_id, her = None, None
        env = parts[-3] if len(parts) >= 3 else "env"
        curriculum = parts[-2] if len(parts) >= 2 else "run"
        seed = parts[-1].split("=", 1)[1] if parts[-1].startswith("seed=") else None
    try:
        seed = int(seed) if seed is not None else None
    except (TypeError, ValueError):
        seed = None
    return Run(
        path=run_dir,
        env=str(env),
        env_id=None if env_id is None else str(env_id),
        curriculum=str(curriculum),
        her=True if her is None else bool(her),
        seed=seed,
        overrides=_parse_overrides(run_dir / ".hydra" / "overrides.yaml"),
        steps=steps,
        values=values,
    )


def trailing_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of each point and the ``window - 1`` before it (fewer at the start); ``window`` 1 is the identity.

    Per run, before seeds are aggregated: evaluation with a few episodes per epoch is noisy,
    and a trailing window never looks ahead of the step it is drawn at.
    """
    if window < 1:
        raise ValueError(f"the smoothing window must be >= 1, got {window}")
    values = np.asarray(values, dtype=float)
    if window == 1:
        return values.copy()  # exact (the cumulative-sum route rounds)
    total = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, len(values) + 1)
    start = np.maximum(idx - window, 0)
    return (total[idx] - total[start]) / (idx - start)


# ---------------------------------------------------------------------------- grouping
def method_name(curriculum: str, her: bool) -> str:
    """The paper's name of a curriculum x HER combination (VDS+HER, HER, VDS, DDPG)."""
    return METHOD_NAMES.get((curriculum, her), f"{curriculum}+HER" if her else curriculum)


def _ignored(key: str) -> bool:
    return key in IGNORED_OVERRIDES or key.startswith(IGNORED_PREFIXES)


def assign_lines(runs: list[Run], line_keys: list[str] | None = None) -> None:
    """Set ``run.line``: the method name plus the swept overrides that differ between runs.

    With ``line_keys`` (config keys, e.g. ``curriculum.disagreement``) the line is
    ``key=value`` of those keys instead, read from each run's ``.hydra/config.yaml``.
    """
    if line_keys:
        from omegaconf import OmegaConf

        for run in runs:
            cfg_path = run.path / ".hydra" / "config.yaml"
            cfg = OmegaConf.load(cfg_path) if cfg_path.is_file() else OmegaConf.create({})
            run.line = " ".join(f"{k.rsplit('.', 1)[-1]}={_select(cfg, k)}" for k in line_keys)
        return
    keys = sorted({k for r in runs for k in r.overrides if not _ignored(k)})
    varying = [k for k in keys if len({r.overrides.get(k) for r in runs}) > 1]
    for run in runs:
        extra = [f"{k.rsplit('.', 1)[-1]}={run.overrides[k]}" for k in varying if k in run.overrides]
        run.line = " ".join([method_name(run.curriculum, run.her), *extra])


def env_title(run: Run) -> str:
    """``FetchPush`` from ``FetchPush-v4``, ``MazeA`` from ``vds_torchrl/MazeA-v0``; else the env name."""
    if run.env_id:
        return run.env_id.rsplit("/", 1)[-1].rsplit("-v", 1)[0]
    return run.env


def _env_sort_key(title: str) -> tuple:
    return (TASK_ORDER.index(title) if title in TASK_ORDER else len(TASK_ORDER)), title


def _line_sort_key(line: str) -> tuple:
    head = line.split(" ", 1)[0]
    return (METHOD_ORDER.index(head) if head in METHOD_ORDER else len(METHOD_ORDER)), line


def bootstrap_band(
    per_run: np.ndarray, n_boot: int = 2000, ci: float = 95.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of the mean over runs (axis 0), per step; a single run gives a zero-width band."""
    n = per_run.shape[0]
    if n < 2:
        return per_run.mean(axis=0), per_run.mean(axis=0)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    boot = per_run[idx].mean(axis=1)  # [n_boot, steps]
    alpha = (100.0 - ci) / 2.0
    return np.percentile(boot, alpha, axis=0), np.percentile(boot, 100.0 - alpha, axis=0)


def aggregate(runs: list[Run], n_boot: int = 2000, ci: float = 95.0, seed: int = 0) -> list[Curve]:
    """Group runs by env x line and align each group on the ``env_steps`` common to its runs."""
    groups: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for run in runs:
        groups[(run.env, run.line)].append(run)
    curves = []
    for (env, line), members in groups.items():
        members.sort(key=lambda r: (r.seed is None, r.seed, str(r.path)))
        common = members[0].steps
        for r in members[1:]:
            common = np.intersect1d(common, r.steps)
        notes = []
        if len(common) == 0:
            print(
                f"vds-plot: {env} / {line}: the runs share no env_steps value; skipped "
                f"({', '.join(str(r.path) for r in members)})",
                file=sys.stderr,
            )
            continue
        if any(len(r.steps) != len(common) for r in members):
            lengths = sorted({len(r.steps) for r in members})
            notes.append(f"runs have {lengths} points; using the {len(common)} env_steps common to all {len(members)}")
        seeds = [r.seed for r in members]
        if len(set(seeds)) != len(seeds):
            notes.append(f"repeated seeds {seeds}: every run folder counts as one sample")
        per_run = np.stack([r.values[np.searchsorted(r.steps, common)] for r in members])
        low, high = bootstrap_band(per_run, n_boot, ci, seed)
        curves.append(
            Curve(
                env=env,
                env_title=env_title(members[0]),
                line=line,
                curriculum=members[0].curriculum,
                her=members[0].her,
                runs=members,
                steps=common,
                per_run=per_run,
                mean=per_run.mean(axis=0),
                low=low,
                high=high,
                notes=notes,
            )
        )
    curves.sort(key=lambda c: (_env_sort_key(c.env_title), _line_sort_key(c.line)))
    return curves


# ---------------------------------------------------------------------------- numbers
def area_under_curve(steps: np.ndarray, mean: np.ndarray) -> float:
    """Trapezoid area of the mean curve over ``env_steps``, divided by the step range (a mean success)."""
    if len(steps) < 2 or steps[-1] == steps[0]:
        return float(mean[-1])
    return float(np.trapezoid(mean, steps) / (steps[-1] - steps[0]))


def steps_to(steps: np.ndarray, mean: np.ndarray, threshold: float) -> float | None:
    """First ``env_steps`` at which the mean curve is ``>= threshold``; ``None`` if it never is."""
    hit = np.nonzero(mean >= threshold)[0]
    return float(steps[hit[0]]) if len(hit) else None


def _steps_col(t: float) -> str:
    return f"steps_to_{t:g}"


def summary_rows(curves: list[Curve], thresholds: tuple[float, ...] = (0.5, 0.9)) -> list[dict]:
    """One row per env x line with the numbers of the tables (see the module docstring)."""
    rows = []
    for c in curves:
        row = {
            "env": c.env,
            "task": c.env_title,
            "method": c.line,
            "curriculum": c.curriculum,
            "her": c.her,
            "seeds": len(c.runs),
            "seed_list": " ".join("?" if s is None else str(s) for s in c.seeds),
            "final_env_steps": int(c.steps[-1]),
            "final_success": float(c.mean[-1]),
            "final_ci_low": float(c.low[-1]),
            "final_ci_high": float(c.high[-1]),
            "auc": area_under_curve(c.steps, c.mean),
        }
        for t in thresholds:
            hit = steps_to(c.steps, c.mean, t)
            row[_steps_col(t)] = None if hit is None else int(hit)
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------- outputs
def write_tables(
    rows: list[dict],
    curves: list[Curve],
    out_dir: Path,
    thresholds: tuple[float, ...],
    metric: str,
    ci: float,
    smooth: int = 1,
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
    paths[1].write_text(markdown_table(rows, thresholds, metric, ci, smooth))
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
) -> str:
    """The summary as a GitHub markdown table."""
    head = ["task", "method", "seeds", f"final {metric} [{ci:g}% CI]", "AUC", *(f"steps to {t:g}" for t in thresholds)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for r in rows:
        cells = [
            r["task"],
            r["method"],
            str(r["seeds"]),
            f"{r['final_success']:.3f} [{r['final_ci_low']:.3f}, {r['final_ci_high']:.3f}]",
            f"{r['auc']:.3f}",
        ]
        cells += ["—" if r[_steps_col(t)] is None else f"{r[_steps_col(t)]:,}" for t in thresholds]
        lines.append("| " + " | ".join(cells) + " |")
    notes = [
        "final: the mean over seeds at the last common env_steps; AUC: trapezoid area of the mean curve over "
        "env_steps divided by the step range; steps to x: first env_steps where the mean curve is >= x "
        "(— : never)."
    ]
    if smooth > 1:
        notes.append(f"Each run's curve is a trailing mean over {smooth} evaluations before seeds are aggregated.")
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"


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
    legend_h = 0.45  # inches kept free under the panels for the shared legend
    height = 3.1 * nrows + legend_h
    # at least 6.5 inches wide so the title fits when there are only one or two panels
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(6.5, 4.0 * ncols), height), squeeze=False)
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
    labels = sorted(handles, key=_line_sort_key)
    fig.legend(
        [handles[k] for k in labels],
        labels,
        loc="lower center",
        ncol=min(len(labels), 6),
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(f"{metric} (mean, {ci:g}% bootstrap CI over seeds)", fontsize=11)
    fig.tight_layout(rect=(0, legend_h / height, 1, 1 - 0.3 / height))
    out_base.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out_base.with_suffix(f".{fmt}")
        fig.savefig(path, dpi=150)
        paths.append(path)
    plt.close(fig)
    return paths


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
    if args.smooth < 1:
        print(f"vds-plot: --smooth must be >= 1, got {args.smooth}", file=sys.stderr)
        return 2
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
    written += write_tables(rows, curves, out_dir, thresholds, args.metric, args.ci, args.smooth)
    print(f"vds-plot: {len(runs)} runs, {len(curves)} curves in {len({c.env for c in curves})} panels")
    print(markdown_table(rows, thresholds, args.metric, args.ci, args.smooth))
    for path in written:
        print(f"vds-plot: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

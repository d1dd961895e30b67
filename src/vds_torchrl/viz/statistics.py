"""Aggregate statistics of a sweep with ``rliable`` (Agarwal et al. 2021), the numbers of ``vds-plot``'s tables.

The inputs are per-run scalars of each task x method (one run per seed): the final success
(the run's value at the last ``env_steps`` common to its group) and the normalised AUC (the
trapezoid area of the run's curve over the step range), the same definitions as
:mod:`vds_torchrl.viz.results`, so the mean over seeds of either is the summary's
``final_success`` / ``auc``. From them, for each score:

* IQM (25 % trimmed mean, ``scipy.stats.trim_mean(x, 0.25)`` over all runs x tasks; with 3
  or fewer runs it trims nothing and equals the mean) and mean, with stratified-bootstrap CIs
  (runs resampled within each task, tasks kept: the uncertainty of rerunning the seeds);
* P(ref > X): the probability that a run of the reference method scores more than a run of X
  on the same task (Mann-Whitney U / (n_ref n_X), ties count 1/2), averaged over tasks, with
  CIs from resampling both methods' runs independently within each task;
* a performance profile (fraction of runs whose final score exceeds tau) with CI bands.

Rows: one per task x method, and, when the sweep has several tasks, one ``aggregate`` row
per method run on two or more tasks, over the score matrix [runs, tasks] of those tasks (a
method run on one task has no aggregate row: it would repeat that task's). rliable needs the
same run count on every task of a matrix: a method with unequal seed counts keeps, on every
task, its first ``k`` runs by seed (``k`` the smallest count; noted in the table). P(ref > X)
of an aggregate uses the tasks both methods have, and is empty when they share only one.
The reference's own P column is empty.

rliable draws its bootstrap indices from numpy's global RNG: every estimate reseeds it with
the same ``seed`` (so a number does not depend on which other methods are in the sweep) and
restores the caller's state afterwards.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vds_torchrl.viz.results import AGGREGATE, Curve, area_under_curve, line_sort_key

# the summary's columns, final success first, then the same for the AUC: stable names (tables are parsed)
STAT_COLUMNS = (
    "iqm",
    "iqm_ci_low",
    "iqm_ci_high",
    "mean_ci_low",
    "mean_ci_high",
    "p_improvement",
    "p_improvement_ci_low",
    "p_improvement_ci_high",
)
SCORES = {"": "final", "auc_": "auc"}  # column prefix -> score
STAT_FIELDS = tuple(prefix + c for prefix in SCORES for c in STAT_COLUMNS)
REFERENCE_CURRICULA = ("vds", "vds_light")  # the default reference: the first VDS variant present


@dataclass
class MethodScores:
    """Per-run scalars of one task x method, runs in seed order."""

    task: str  # the env name (the summary's ``env`` column)
    method: str  # the line label (``VDS+HER``, ...)
    curriculum: str
    her: bool
    seeds: list
    final: np.ndarray  # [runs]
    auc: np.ndarray  # [runs]


@dataclass
class Statistics:
    """Everything the tables need: ``values[(task or AGGREGATE, method)]`` maps each of ``STAT_FIELDS``."""

    reference: str | None
    values: dict[tuple[str, str], dict[str, float | None]]
    aggregates: list[dict] = field(default_factory=list)  # summary rows of the aggregate, one per method
    notes: list[str] = field(default_factory=list)


def scores_from_curves(curves: list[Curve]) -> list[MethodScores]:
    """Final success and normalised AUC of every run of every curve (runs are already in seed order)."""
    return [
        MethodScores(
            task=c.env,
            method=c.line,
            curriculum=c.curriculum,
            her=c.her,
            seeds=c.seeds,
            final=c.per_run[:, -1].astype(float),
            auc=np.array([area_under_curve(c.steps, row) for row in c.per_run]),
        )
        for c in curves
    ]


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as e:  # rliable is in the `plot` extra only
        raise ImportError(
            f"vds-plot statistics need rliable ({e}): pip install 'vds_torchrl[plot]', or pass --no-stats"
        ) from e
    return library, metrics


@contextlib.contextmanager
def _seeded(seed: int):
    # rliable's StratifiedBootstrap ignores its random_state for the indices (np.random.choice)
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interval_estimates(matrix: np.ndarray, reps: int = 2000, ci: float = 95.0, seed: int = 0) -> dict:
    """``{"iqm": (point, low, high), "mean": (...)}`` of a [runs, tasks] matrix, stratified-bootstrap CIs."""
    library, metrics = _rliable()

    def iqm_and_mean(scores):
        return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores)])

    with _seeded(seed):
        point, interval = library.get_interval_estimates(
            {"m": np.asarray(matrix, dtype=float)}, iqm_and_mean, reps=reps, confidence_interval_size=ci / 100
        )
    (p, lo, hi) = (point["m"], interval["m"][0], interval["m"][1])
    return {"iqm": (float(p[0]), float(lo[0]), float(hi[0])), "mean": (float(p[1]), float(lo[1]), float(hi[1]))}


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int = 2000, ci: float = 95.0, seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y) averaged over tasks and its CI; ``x`` [runs_x, tasks], ``y`` [runs_y, tasks] (run counts may differ)."""
    library, metrics = _rliable()
    with _seeded(seed):
        point, interval = library.get_interval_estimates(
            {"xy": [np.asarray(x, dtype=float), np.asarray(y, dtype=float)]},
            metrics.probability_of_improvement,
            reps=reps,
            confidence_interval_size=ci / 100,
        )
    return float(point["xy"]), float(np.ravel(interval["xy"][0])[0]), float(np.ravel(interval["xy"][1])[0])


def resolve_reference(scores: list[MethodScores], reference: str | None = None) -> str | None:
    """The method P(ref > X) is about: ``reference`` as a line label or a curriculum name (its first line);
    by default the first line of ``vds``, else of ``vds_light``; ``None`` if there is none."""
    lines = sorted({s.method for s in scores}, key=line_sort_key)
    if reference is not None and reference in lines:
        return reference
    for cur in [reference] if reference is not None else REFERENCE_CURRICULA:
        match = [m for m in lines if any(s.method == m and s.curriculum == cur for s in scores)]
        if match:
            return match[0]
    if reference is not None:
        raise ValueError(f"reference method {reference!r} is neither a line nor a curriculum of the sweep: {lines}")
    return None


def score_matrix(members: list[MethodScores], score: str) -> np.ndarray:
    """[k, tasks] matrix of one method's ``score`` over ``members`` (one per task), ``k`` the smallest run count."""
    k = min(len(m.seeds) for m in members)
    return np.stack([getattr(m, score)[:k] for m in members], axis=1)


def _fill(values: dict, prefix: str, est: dict | None, p: tuple | None) -> None:
    if est is not None:
        values[prefix + "iqm"], values[prefix + "iqm_ci_low"], values[prefix + "iqm_ci_high"] = est["iqm"]
        _, values[prefix + "mean_ci_low"], values[prefix + "mean_ci_high"] = est["mean"]
    if p is not None:
        values[prefix + "p_improvement"], values[prefix + "p_improvement_ci_low"] = p[:2]
        values[prefix + "p_improvement_ci_high"] = p[2]


def compute_statistics(
    scores: list[MethodScores],
    reference: str | None = None,
    reps: int = 2000,
    ci: float = 95.0,
    seed: int = 0,
    titles: dict[str, str] | None = None,
) -> Statistics:
    """Per task and (several tasks) aggregated: IQM, mean and P(ref > X) of final success and AUC, with CIs.

    ``titles`` maps env names to the names the notes use (``MazeA``); ``reference``: see
    :func:`resolve_reference`.
    """
    titles = titles or {}
    ref = resolve_reference(scores, reference)
    tasks = list(dict.fromkeys(s.task for s in scores))
    methods = sorted({s.method for s in scores}, key=line_sort_key)
    by_key = {(s.task, s.method): s for s in scores}
    stats = Statistics(reference=ref, values={})
    notes = stats.notes
    if ref is None:
        notes.append("no VDS line in the sweep: the P(ref > X) columns are empty (choose one with --reference)")
    for s in scores:
        row = stats.values[(s.task, s.method)] = dict.fromkeys(STAT_FIELDS)
        base = by_key.get((s.task, ref))
        for prefix, score in SCORES.items():
            x = getattr(s, score)[:, None]
            p = None
            if base is not None and s.method != ref:
                p = probability_of_improvement(getattr(base, score)[:, None], x, reps, ci, seed)
            _fill(row, prefix, interval_estimates(x, reps, ci, seed), p)
    if len(tasks) < 2:
        return stats  # an aggregate over one task would repeat its rows
    for method in methods:
        members = [by_key[(t, method)] for t in tasks if (t, method) in by_key]
        k = min(len(m.seeds) for m in members)
        names = ", ".join(titles.get(m.task, m.task) for m in members)
        if len(members) < 2:  # its aggregate would repeat its one task's row under another name
            notes.append(f"no aggregate of {method}: it was run on one task ({names})")
            continue
        if len(members) < len(tasks):
            n = len(members)
            notes.append(f"aggregate of {method}: over the {n} task{'s' * (n > 1)} it was run on ({names})")
        if any(len(m.seeds) > k for m in members):
            counts = ", ".join(f"{titles.get(m.task, m.task)} {len(m.seeds)}" for m in members)
            notes.append(f"aggregate of {method}: the first {k} seeds of each task (seeds per task: {counts})")
        row = stats.values[(AGGREGATE, method)] = dict.fromkeys(STAT_FIELDS)
        both = [] if ref is None or method == ref else [m.task for m in members if (m.task, ref) in by_key]
        for prefix, score in SCORES.items():
            p = None
            if len(both) > 1:  # over one shared task it is that task's P; the aggregate leaves it empty
                ref_m = score_matrix([by_key[(t, ref)] for t in both], score)
                x_m = score_matrix([by_key[(t, method)] for t in both], score)
                p = probability_of_improvement(ref_m, x_m, reps, ci, seed)
            _fill(row, prefix, interval_estimates(score_matrix(members, score), reps, ci, seed), p)
        seed_lists = {" ".join("?" if s is None else str(s) for s in m.seeds[:k]) for m in members}
        stats.aggregates.append(
            {
                "env": AGGREGATE,
                "task": AGGREGATE,
                "method": method,
                "curriculum": members[0].curriculum,
                "her": members[0].her,
                "seeds": k,
                "seed_list": seed_lists.pop() if len(seed_lists) == 1 else "",
                "final_env_steps": None,
                "final_success": float(score_matrix(members, "final").mean()),  # rliable's aggregate_mean
                "final_ci_low": None,  # the percentile band is per task; see mean_ci_*
                "final_ci_high": None,
                "auc": float(score_matrix(members, "auc").mean()),
            }
        )
    return stats


def with_statistics(rows: list[dict], stats: Statistics) -> list[dict]:
    """The summary rows with ``STAT_FIELDS`` appended, then the aggregate rows (other columns empty)."""
    out = [{**r, **stats.values[(r["env"], r["method"])]} for r in rows]
    fields = list(rows[0]) if rows else []
    for agg in stats.aggregates:
        out.append({**dict.fromkeys(fields), **agg, **stats.values[(AGGREGATE, agg["method"])]})
    return out


def performance_profile_figure(
    scores: list[MethodScores],
    out_base: Path,
    formats: tuple[str, ...] = ("png",),
    colors: dict[str, str] | None = None,
    reps: int = 2000,
    ci: float = 95.0,
    seed: int = 0,
    metric: str = "eval/success_rate",
) -> list[Path]:
    """Performance profile of final success over all tasks (one line and CI band per method); returns the files."""
    import matplotlib

    matplotlib.use("Agg")  # before rliable.plot_utils imports pyplot: files only, no display
    import matplotlib.pyplot as plt

    library, _ = _rliable()
    from rliable import plot_utils

    methods = sorted({s.method for s in scores}, key=line_sort_key)
    matrices = {m: score_matrix([s for s in scores if s.method == m], "final") for m in methods}
    values = np.concatenate([v.ravel() for v in matrices.values()])
    lo, hi = (0.0, 1.0) if values.min() >= 0 and values.max() <= 1 else (float(values.min()), float(values.max()))
    taus = np.linspace(lo, hi, 101)
    with _seeded(seed):
        # the profile rliable calls a score distribution (fraction of runs x tasks above each tau), vectorised
        # over tau: rliable's default np.vectorize loop gives the same numbers ~20x slower
        profiles, cis = library.create_performance_profile(
            matrices,
            taus,
            custom_profile_func=lambda m, t: (m.reshape(-1, 1) > np.asarray(t)[None, :]).mean(axis=0),
            reps=reps,
            confidence_interval_size=ci / 100,
        )
    cycle = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 10)
    colors = {m: (colors or {}).get(m) or next(cycle) for m in methods}
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    plot_utils.plot_performance_profiles(
        profiles,
        taus,
        performance_profile_cis=cis,
        colors=colors,
        ax=ax,
        xlabel=rf"final {metric} $\tau$",
        ylabel=r"fraction of runs with score $> \tau$",
        labelsize="medium",
        ticklabelsize="medium",
        legend=True,
        legendsize="small",
    )
    n_tasks = len({s.task for s in scores})
    ax.set_title(f"performance profile over {n_tasks} task{'s' * (n_tasks > 1)} ({ci:g}% stratified CI)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out_base, formats)


def save_figure(fig, out_base: Path, formats: tuple[str, ...]) -> list[Path]:
    """Write ``fig`` as ``out_base.<fmt>`` for every format (150 dpi), close it; returns the paths (vds-plot's figures)."""
    import matplotlib.pyplot as plt

    out_base.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out_base.with_suffix(f".{fmt}")
        fig.savefig(path, dpi=150)
        paths.append(path)
    plt.close(fig)
    return paths

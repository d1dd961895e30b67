"""Run folders of a sweep as learning curves, aggregated over seeds, and their summary numbers.

The loading and statistics side of ``vds-plot`` (:mod:`vds_torchrl.viz.plot_results` draws
and writes them). A run folder is a folder with ``metrics.jsonl``; ``.hydra/config.yaml`` and
``.hydra/overrides.yaml`` give env, curriculum, HER flag, seed and the swept overrides.

Definitions (so that the tables can be checked by hand): the runs of a group are aligned on
the ``env_steps`` values present in all of them; the mean curve is the per-step mean over
runs; final success is its last value; AUC is ``trapezoid(mean, steps) / (steps[-1] -
steps[0])`` (the value itself for a single point); steps-to-threshold is the first
``env_steps`` whose mean is ``>= threshold``, empty if none. The band is the percentile
bootstrap over runs (``n_boot`` resamples, fixed ``seed``). Tasks are ordered as the env
registry lists them (:data:`vds_torchrl.envs.registry.ENVS`: Fetch, Hand, then the mazes),
tasks it does not know after them by name.

No wandb, no torch: it runs anywhere the sweep folder is, e.g. on a login node.
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vds_torchrl.envs.registry import ENVS
from vds_torchrl.metrics_file import read_metric_rows

# paper names of the methods: (curriculum, HER enabled) -> label
METHOD_NAMES = {
    ("vds", True): "VDS+HER",
    ("uniform", True): "HER",
    ("vds", False): "VDS",
    ("uniform", False): "DDPG",
    ("vds_light", True): "VDS-light+HER",
    ("alp_gmm", True): "ALP-GMM+HER",
    ("covar_gmm", True): "Covar-GMM+HER",
    ("riac", True): "RIAC+HER",
    ("goal_gan", True): "GoalGAN+HER",
    ("mega", True): "MEGA+HER",
    ("omega", True): "OMEGA+HER",
}
METHOD_ORDER = (
    *("VDS+HER", "VDS-light+HER", "HER", "ALP-GMM+HER", "Covar-GMM+HER", "RIAC+HER", "GoalGAN+HER"),
    *("MEGA+HER", "OMEGA+HER", "VDS", "DDPG"),
)
# overrides that never define a line: the panel, the seed, the method's own parts and bookkeeping
IGNORED_OVERRIDES = {
    *("seed", "env", "experiment", "debug", "logger", "curriculum", "algo", "algo.her.enabled", "curriculum.name"),
    *("device", "resume", "trainer.progress_bar", "trainer.num_threads", "trainer.checkpoint_every"),
    "trainer.n_epochs",  # a budget: a run extended past it (resume) learns the same curve to there
}
# viz.*: figures restore every RNG stream they touch, so they cannot change a curve
IGNORED_PREFIXES = ("hydra.", "hydra/", "logger.", "env.", "viz.")

NAMED_BY_METHOD = {None, "ddpg", "ddpg_her"}  # algo presets the method name already says (HER / DDPG)

AGGREGATE = "aggregate"  # task (and env) of the summary rows over all tasks (rliable statistics)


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
    config: object = None  # the resolved ``.hydra/config.yaml`` (None without Hydra files)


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
    for row in read_metric_rows(jsonl):  # lines cut short by a run still writing (or killed) are skipped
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
    cfg = OmegaConf.load(cfg_path) if cfg_path.is_file() else None
    if cfg is not None:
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
        config=cfg,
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
    """Set ``run.line``: the method name, an ``algo=`` preset other than DDPG's (``HER algo=sac_her``)
    and the swept overrides that differ between runs of its task (per task: a budget set per maze
    must not split a method's line). With ``line_keys`` (config keys, e.g. ``curriculum.disagreement``)
    the line is ``key=value`` of those keys instead, read from each run's ``.hydra/config.yaml``.
    """
    if line_keys:
        for run in runs:
            values = [None if run.config is None else _select(run.config, k) for k in line_keys]
            run.line = " ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in zip(line_keys, values))
        return
    for task in dict.fromkeys(r.env for r in runs):
        task_runs = [r for r in runs if r.env == task]
        keys = sorted({k for r in task_runs for k in r.overrides if not _ignored(k)})
        resolved = {k: [_resolved(r, k) for r in task_runs] for k in keys}
        varying = [k for k in keys if len(set(resolved[k])) > 1]
        # values the untyped runs have: a run that typed one of them is on their line
        untyped = {k: {v for r, v in zip(task_runs, resolved[k]) if k not in r.overrides} for k in varying}
        for i, run in enumerate(task_runs):
            extra = [
                f"{k.rsplit('.', 1)[-1]}={run.overrides[k]}"
                for k in varying
                if k in run.overrides and resolved[k][i] not in untyped[k]
            ]
            algo = run.overrides.get("algo")
            if algo not in NAMED_BY_METHOD:
                extra.insert(0, f"algo={algo}")
            run.line = " ".join([method_name(run.curriculum, run.her), *extra])


def _resolved(run: Run, key: str) -> str | None:
    """``key`` in the run's resolved config (so a restated default splits no line), else as typed."""
    from omegaconf import OmegaConf

    value = None if run.config is None else _select(run.config, key)
    return run.overrides.get(key) if value is None or OmegaConf.is_config(value) else str(value)


def env_title(env: str, env_id: str | None = None) -> str:
    """``FetchPush`` from ``FetchPush-v4``, ``MazeA`` from ``vds_torchrl/MazeA-v0`` (the registry's id without
    ``env_id``); else the env name."""
    env_id = env_id or (ENVS[env].id if env in ENVS else None)
    return env_id.rsplit("/", 1)[-1].rsplit("-v", 1)[0] if env_id else env


def task_sort_key(env: str, env_id: str | None = None) -> tuple:
    """Position of a task in the env registry (matched by env name or gymnasium id); unknown ones last, by name."""
    for i, (name, spec) in enumerate(ENVS.items()):
        if env == name or (env_id is not None and env_id == spec.id):
            return (0, i, "")
    return (1, 0, env)


def line_sort_key(line: str) -> tuple:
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
                env_title=env_title(members[0].env, members[0].env_id),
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
    curves.sort(key=lambda c: (task_sort_key(c.env, c.runs[0].env_id), line_sort_key(c.line)))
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


def steps_column(t: float) -> str:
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
            row[steps_column(t)] = None if hit is None else int(hit)
        rows.append(row)
    return rows


def unequal_budget_notes(rows: list[dict]) -> list[str]:
    """A warning per task whose methods' "final" values sit at different env_steps (a run still going, or stopped)."""
    by_task: dict[str, dict[str, int]] = defaultdict(dict)
    for r in (r for r in rows if r["task"] != AGGREGATE and r.get("final_env_steps") is not None):
        by_task[r["task"]][r["method"]] = int(r["final_env_steps"])
    notes = []
    for task, steps in by_task.items():
        if len(set(steps.values())) > 1:
            shown = ", ".join(f"{m} {s:,}" for m, s in steps.items())
            notes.append(
                f"**{task}: the methods' final values are at different env_steps** ({shown}); compare with care."
            )
    return notes


def single_seed_notes(rows: list[dict]) -> list[str]:
    """A warning naming the methods run on one seed only: their CIs and P(ref > X) collapse to a point."""
    alone = defaultdict(list)
    for r in (r for r in rows if r["task"] != AGGREGATE and r.get("seeds") == 1):
        alone[r["method"]].append(r["task"])
    if not alone:
        return []
    shown = ", ".join(f"{m} ({', '.join(tasks)})" for m, tasks in alone.items())
    return [
        f"**One seed only**: {shown}; their CIs and P(ref > X) have no spread (a point), so they decide nothing yet."
    ]

"""Run-folder metric files and the optional wandb sink.

Conventions (docs/sweeps.md): every run writes ``metrics.jsonl`` (one JSON object per
epoch) whatever the backend; ``csv`` and ``wandb`` add ``metrics.csv``. wandb runs are
offline by default and follow one naming scheme so that a sweep lands on one dashboard:

* project ``logger.project``; group ``logger.group`` or ``<env>-<curriculum>``, prefixed
  with the Hydra experiment name (``experiment=...``) when one is chosen;
* run name ``<env>-<curriculum>-seed<n>``; tags ``logger.tags`` plus env, curriculum,
  ``her``/``no_her`` and the experiment name;
* the fully resolved config as the run config and as ``resolved_config.yaml`` in the run files;
* job type ``train`` (``eval`` for evaluation jobs);
* metric namespaces ``train/``, ``eval/``, ``curriculum/``, ``time/``, all plotted against
  ``env_steps`` (``define_metric``).

A wandb failure (no network, no API key, bad settings) never stops a run: an online run
that cannot start falls back to an offline one (``wandb sync <dir>`` uploads it later),
and if wandb cannot start at all the local files carry on alone.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: metric namespaces that wandb plots against ``env_steps``
NAMESPACES = ("train", "eval", "curriculum", "time")
#: the x-axis of every wandb chart
STEP_METRIC = "env_steps"
WANDB_MODES = ("offline", "online", "disabled")


def _hydra_context() -> dict[str, Any]:
    """Experiment name, overrides and run folder of the current Hydra job ({} outside Hydra)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        if not HydraConfig.initialized():
            return {}
        hc = HydraConfig.get()
        return {
            "experiment": hc.runtime.choices.get("experiment"),
            "overrides": list(hc.overrides.task),
            "output_dir": hc.runtime.output_dir,
        }
    except Exception:  # noqa: BLE001 - the context only decorates the wandb run
        return {}


def wandb_conventions(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Complete the ``wandb.init`` kwargs built by the trainer with the project's conventions.

    Adds the experiment name to the group (unless ``logger.group`` was set explicitly), the
    automatic tags, the Hydra context to the config and the default job type. The input is not
    modified.
    """
    kw = dict(kwargs)
    config = dict(kw.get("config") or {})
    ctx = _hydra_context()
    experiment = ctx.get("experiment")
    explicit_group = (config.get("logger") or {}).get("group")
    if experiment and not explicit_group and kw.get("group") and not str(kw["group"]).startswith(f"{experiment}-"):
        kw["group"] = f"{experiment}-{kw['group']}"
    tags = list(kw.get("tags") or [])
    env_name = (config.get("env") or {}).get("name")
    curriculum = (config.get("curriculum") or {}).get("name")
    her = ((config.get("algo") or {}).get("her") or {}).get("enabled")
    auto = [env_name, curriculum, None if her is None else ("her" if her else "no_her"), experiment]
    for tag in auto:
        if tag and tag not in tags:
            tags.append(str(tag))
    kw["tags"] = tags
    if ctx:
        config["hydra"] = ctx
    if config:
        kw["config"] = config
    kw.setdefault("job_type", "train")
    return kw


class MetricsWriter:
    """One JSON object per epoch in ``metrics.jsonl`` (always), plus ``metrics.csv`` and wandb if asked.

    ``wandb_kwargs`` are ``wandb.init`` arguments (``name``, ``project``, ``mode``, ``group``,
    ``tags``, ``job_type``, ``config``, ...); see the module docstring for the conventions added.
    wandb failures never stop a run: the message says what happened and how to sync.
    """

    def __init__(self, run_dir: Path, backend: str = "csv", wandb_kwargs: dict[str, Any] | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = self.run_dir / "metrics.jsonl"
        self.csv_path = self.run_dir / "metrics.csv" if backend in ("csv", "wandb") else None
        self._csv_fields: list[str] | None = None
        self.wandb_run = None
        self.wandb_logger = None
        self.wandb_mode: str | None = None  # the mode the wandb run actually got
        if backend == "wandb":
            self._start_wandb(wandb_kwargs or {})
        elif backend not in ("csv", "none"):
            raise ValueError(f"unknown logger.backend {backend!r}; choose wandb, csv or none")

    # ------------------------------------------------------------------ wandb
    def _start_wandb(self, kwargs: dict[str, Any]) -> None:
        kwargs = wandb_conventions(kwargs)
        mode = str(kwargs.pop("mode", "offline"))
        if mode not in WANDB_MODES:
            self._warn(f"unknown logger.mode {mode!r} (choose {', '.join(WANDB_MODES)}); using offline")
            mode = "offline"
        # an online run that cannot start is retried offline so that its data can still be synced
        attempts = [mode] if mode != "online" else ["online", "offline"]
        errors = []
        for attempt in attempts:
            try:
                self.wandb_logger, self.wandb_run = self._init_wandb(attempt, dict(kwargs))
                self.wandb_mode = attempt
                break
            except Exception as err:  # noqa: BLE001 - any wandb failure must leave the run going
                errors.append(f"{attempt}: {type(err).__name__}: {err}")
        if self.wandb_run is None:
            self._warn(
                f"wandb could not start ({'; '.join(errors)}); metrics go to {self.jsonl_path} "
                f"(and metrics.csv) only; `vds-plot` reads them without wandb"
            )
            return
        if errors:
            self._warn(
                f"wandb could not go online ({errors[0]}); logging offline to {self.wandb_dir}. "
                f"Upload later with `wandb sync {self.wandb_dir}`"
            )
        elif self.wandb_mode == "offline":
            log.info("wandb offline run in %s; upload it with `wandb sync %s`", self.wandb_dir, self.wandb_dir)
        if self.wandb_mode != "disabled":  # a disabled run has no folder of its own
            self._save_resolved_config(kwargs.get("config"))

    def _init_wandb(self, mode: str, kwargs: dict[str, Any]):
        """Start a wandb run through torchrl's ``WandbLogger``; returns ``(logger, run)`` or raises."""
        import wandb
        from torchrl.record.loggers import WandbLogger

        # WandbLogger sets WANDB_MODE=dryrun process-wide for offline runs; restore it so that the
        # next run of this process (joblib workers run several jobs, tests run many) picks its own mode
        saved_mode = os.environ.get("WANDB_MODE")
        try:
            if mode != "disabled":
                # wandb's own default wait for an unreachable server is 90 s (plus resume queries);
                # WANDB_INIT_TIMEOUT still overrides it
                timeout = float(os.environ.get("WANDB_INIT_TIMEOUT", 30))
                kwargs.setdefault("settings", wandb.Settings(init_timeout=timeout))
            logger = WandbLogger(
                exp_name=kwargs.pop("name"),
                offline=mode == "offline",
                save_dir=str(self.run_dir),
                project=kwargs.pop("project", None),
                mode=mode,
                log_env_packages=False,
                # a resumed run (the trainer passes its id) continues the same wandb run; a new run has no id,
                # and "allow" (torchrl's default) would only add a server round trip
                resume="allow" if kwargs.get("id") else None,
                **kwargs,
            )
            run = logger.experiment
            if run is None:
                raise RuntimeError("wandb.init returned no run")
            run.define_metric(STEP_METRIC)
            run.define_metric("epoch", step_metric=STEP_METRIC)
            for ns in NAMESPACES:
                run.define_metric(f"{ns}/*", step_metric=STEP_METRIC)
            return logger, run
        except BaseException:
            # a half-started run would keep its service process busy; finish it quietly
            try:
                if wandb.run is not None:
                    wandb.run.finish(exit_code=1)
            except Exception:  # noqa: BLE001
                pass
            raise
        finally:
            if saved_mode is None:
                os.environ.pop("WANDB_MODE", None)
            else:
                os.environ["WANDB_MODE"] = saved_mode

    def _save_resolved_config(self, config: dict[str, Any] | None) -> None:
        """Put the resolved config next to wandb's own files, so it travels with ``wandb sync``."""
        if not config or self.wandb_run is None or not getattr(self.wandb_run, "dir", None):
            return
        try:
            from omegaconf import OmegaConf

            path = Path(self.wandb_run.dir) / "resolved_config.yaml"
            path.write_text(OmegaConf.to_yaml(OmegaConf.create(config)))
            self.wandb_run.save(str(path), base_path=str(path.parent), policy="now")
        except Exception as err:  # noqa: BLE001
            self._warn(f"could not save the resolved config to wandb ({err}); it is in .hydra/ of the run folder")

    @property
    def wandb_dir(self) -> Path | None:
        """The wandb run folder (``.../wandb/offline-run-*`` or ``run-*``), the argument of ``wandb sync``."""
        run_dir = getattr(self.wandb_run, "dir", None)
        return Path(run_dir).parent if run_dir else None

    @property
    def wandb_run_id(self) -> str | None:
        return getattr(self.wandb_run, "id", None)

    def _warn(self, msg: str) -> None:
        # the logger, not warnings.warn: under Hydra it reaches both the console and <run>/<job>.log
        log.warning(msg)

    # ------------------------------------------------------------------ logging
    def log(self, metrics: dict[str, float]) -> None:
        """Append one epoch's metrics to every sink; ``env_steps`` is wandb's x-axis."""
        clean = {k: (float(v) if isinstance(v, float) or hasattr(v, "item") else v) for k, v in metrics.items()}
        with self.jsonl_path.open("a") as f:
            # NaN/inf are not JSON: written as null so that any JSON reader takes the file
            f.write(
                json.dumps(
                    {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in clean.items()}
                )
                + "\n"
            )
        if self.csv_path is not None:
            if self._csv_fields is None:
                self._csv_fields = self._adopt_csv(list(clean))
            with self.csv_path.open("a", newline="") as f:
                csv_writer(f, self._csv_fields).writerow(clean)
        if self.wandb_run is not None:
            try:
                self.wandb_logger.log_metrics(clean, override_global_step=True)
            except Exception as err:  # noqa: BLE001
                sync = f"; `wandb sync {self.wandb_dir}` uploads what was logged" if self.wandb_dir else ""
                self._warn(f"wandb logging failed ({err}); continuing with local files{sync}")
                self.wandb_run = None

    def _adopt_csv(self, fields: list[str]) -> list[str]:
        """Columns to append under: an existing file's (a resumed run), widened by any new key.

        Without this a resumed run would write a second header mid-file; a key added since the
        file was started (a newer version) widens the header and leaves old rows' cells empty.
        """
        old_fields, rows = read_metrics_csv(self.csv_path)
        wider = old_fields + [k for k in fields if k not in old_fields]
        # once per process: rewriting also drops the repeated headers of files from earlier versions
        write_metrics_csv(self.csv_path, wider, rows)
        return wider

    def log_images(self, images: dict[str, Path], step: int) -> None:
        """Log image files to wandb as ``wandb.Image`` under ``viz/<name>``, at ``env_steps = step``.

        A no-op without an active wandb run (the files stay in the run folder either way).
        Never raises: a missing file or a wandb error is a warning, and training goes on.
        """
        if self.wandb_run is None or not images:
            return
        try:
            import wandb

            if not getattr(self, "_viz_metric_defined", False):
                # like the scalar namespaces: the image slider follows env_steps, not wandb's own step
                self.wandb_run.define_metric("viz/*", step_metric=STEP_METRIC)
                self._viz_metric_defined = True
            payload: dict[str, Any] = {f"viz/{name}": wandb.Image(str(path)) for name, path in images.items()}
            payload[STEP_METRIC] = int(step)
            self.wandb_run.log(payload)
        except Exception as err:  # noqa: BLE001 - a figure must never stop a run
            self._warn(f"wandb image logging failed ({type(err).__name__}: {err}); the files stay in {self.run_dir}")

    def close(self) -> None:
        """Finish the wandb run (if any) and say where its data is and how to upload it."""
        if self.wandb_run is None:
            return
        where, run_id = self.wandb_dir, self.wandb_run_id
        try:
            self.wandb_run.finish()
        except Exception as err:  # noqa: BLE001
            self._warn(
                f"wandb did not finish cleanly ({err}); local files are complete; "
                f"`wandb sync {where}` uploads the wandb data"
            )
        else:
            if self.wandb_mode == "offline" and where is not None:
                # a resumed run leaves one offline folder per session, all with the same run id
                parts = sorted(where.parent.glob(f"offline-run-*-{run_id}")) if run_id else []
                dirs = " ".join(str(p) for p in parts) if len(parts) > 1 else str(where)
                print(f"vds-train: wandb offline run in {where}; upload it with `wandb sync {dirs}`", flush=True)
        self.wandb_run = None


def read_metrics_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Columns and rows of a ``metrics.csv`` (empty if missing), mending files of earlier versions.

    Resumed runs of earlier versions wrote a header again at each resume, with the columns of
    the version that resumed. A row holding ``epoch`` is such a header: the rows after it follow
    its columns, and the columns returned are the union, in order of appearance.
    """
    path = Path(path)
    if not path.exists():
        return [], []
    fields: list[str] = []
    header: list[str] = []
    rows = []
    with path.open(newline="") as f:
        for row in csv.reader(f):
            if not row:
                continue
            if not header or "epoch" in row:
                header = row
                fields += [k for k in row if k not in fields]
            else:
                rows.append(dict(zip(header, row)))
    return fields, rows


def csv_writer(f, fields: list[str]) -> csv.DictWriter:
    """The one CSV dialect of metric files: csv's default (RFC 4180), unknown keys ignored, gaps empty."""
    return csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")


def write_metrics_csv(path: Path, fields: list[str], rows: list[dict[str, str]]) -> None:
    """Write header and rows atomically (a crash leaves the old file whole)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv_writer(f, fields)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def truncate_metric_files(run_dir: Path, epoch: int) -> None:
    """Drop metric lines of epochs after ``epoch`` (they are redone on resume)."""
    jsonl = Path(run_dir) / "metrics.jsonl"
    if jsonl.exists():
        keep = [
            line
            for line in jsonl.read_text().splitlines()
            if line.strip() and json.loads(line).get("epoch", 0) <= epoch
        ]
        tmp = jsonl.with_name(jsonl.name + ".tmp")
        tmp.write_text("".join(line + "\n" for line in keep))
        tmp.replace(jsonl)
    csv_path = Path(run_dir) / "metrics.csv"
    fields, rows = read_metrics_csv(csv_path)
    if fields:
        write_metrics_csv(csv_path, fields, [r for r in rows if float(r.get("epoch") or 0) <= epoch])

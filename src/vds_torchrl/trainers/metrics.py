"""Run-folder metrics: ``metrics.jsonl`` plus the torchrl loggers of ``logger.backends``.

One mechanism (docs/sweeps.md): :func:`make_metrics_sink` builds a :class:`MetricsSink`
that always writes ``metrics.jsonl`` (one JSON object per epoch, the canonical local record
that ``vds-plot`` reads) and adds one torchrl logger per item of ``logger.backends``:

* ``csv``: torchrl's ``CSVLogger``, one ``step,value`` file per key under
  ``<run>/csv/scalars/<key>.csv`` (``eval/success_rate`` -> ``csv/scalars/eval/success_rate.csv``),
  with ``step = env_steps``; images are referenced in ``<run>/csv/images/<name>.csv``
  (``step,path`` lines, the path relative to the run folder).
* ``wandb``: torchrl's ``WandbLogger``, offline by default, in ``<run>/wandb/``. One naming
  scheme, so that a sweep lands on one dashboard:

  * project ``logger.project``; group ``logger.group`` or ``<env>-<curriculum>``, prefixed
    with the Hydra experiment name (``experiment=...``) when one is chosen;
  * run name ``<env>-<curriculum>-seed<n>``; tags ``logger.tags`` plus env, curriculum,
    ``her``/``no_her`` and the experiment name;
  * the fully resolved config as the run config and as ``resolved_config.yaml`` in the run files;
  * job type ``train``;
  * metric namespaces ``train/``, ``eval/``, ``curriculum/``, ``time/``, ``viz/`` (images), all
    plotted against ``env_steps`` (``define_metric``).

  A wandb failure (no network, no API key, bad settings) never stops a run: an online run
  that cannot start falls back to an offline one (``wandb sync <dir>`` uploads it later), and
  if wandb cannot start at all, or fails later, the other sinks carry on alone.

On resume, :func:`truncate_metric_files` cuts ``metrics.jsonl`` and the CSV files back to the
checkpoint, so that the redone epochs are not written twice.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

from vds_torchrl.config import LoggerBackend, WandbMode
from vds_torchrl.metrics_file import metric_epoch, parse_metric_line

log = logging.getLogger(__name__)

#: metric namespaces that wandb plots against ``env_steps``
NAMESPACES = ("train", "eval", "curriculum", "time")
#: the x-axis of every wandb chart and the ``step`` of the CSV files
STEP_METRIC = "env_steps"
#: the choices of ``logger.mode`` and ``logger.backends``, from their config enums
WANDB_MODES = tuple(m.value for m in WandbMode)
BACKENDS = tuple(b.value for b in LoggerBackend)
#: the CSVLogger's folder inside the run folder (its ``exp_name``; ``log_dir`` is the run folder)
CSV_DIR = "csv"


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
    """Complete ``wandb.init`` kwargs with the project's conventions (the input is not modified).

    Adds the experiment name to the group (unless ``logger.group`` was set explicitly), the
    automatic tags, the Hydra context to the config and the default job type.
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


def wandb_kwargs(cfg, wandb_run_id: str | None = None) -> dict[str, Any]:
    """``wandb.init`` arguments of a run config (before :func:`wandb_conventions`)."""
    from omegaconf import OmegaConf

    kw: dict[str, Any] = dict(
        name=f"{cfg.env.name}-{cfg.curriculum.name}-seed{cfg.seed}",
        project=cfg.logger.project,
        entity=cfg.logger.get("entity"),
        mode=str(cfg.logger.get("mode", "offline")),  # a config Choice prints as its value
        group=cfg.logger.get("group") or f"{cfg.env.name}-{cfg.curriculum.name}",
        tags=list(cfg.logger.get("tags") or []),
        job_type="train",
        config=OmegaConf.to_container(cfg, resolve=True, enum_to_str=True),
    )
    if wandb_run_id:
        kw["id"] = wandb_run_id  # resume the same wandb run
    return kw


def _warn(msg: str) -> None:
    # the logger, not warnings.warn: under Hydra it reaches both the console and <run>/<job>.log
    log.warning(msg)


class MetricsSink:
    """``metrics.jsonl`` (always) plus torchrl loggers, keyed by backend (``"csv"``, ``"wandb"``).

    Build it with :func:`make_metrics_sink`; a bare ``MetricsSink(run_dir)`` writes the jsonl only.
    """

    def __init__(self, run_dir: Path, loggers: dict[str, Any] | None = None, wandb_mode: str | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = self.run_dir / "metrics.jsonl"
        self.loggers: dict[str, Any] = dict(loggers or {})
        self.wandb_mode = wandb_mode  # the mode the wandb run actually got
        self._viz_metric_defined = False

    @property
    def wandb_run(self):
        logger = self.loggers.get("wandb")
        return None if logger is None else logger.experiment

    @property
    def wandb_run_id(self) -> str | None:
        return getattr(self.wandb_run, "id", None)

    @property
    def wandb_dir(self) -> Path | None:
        """The wandb run folder (``.../wandb/offline-run-*`` or ``run-*``), the argument of ``wandb sync``."""
        run_dir = getattr(self.wandb_run, "dir", None)
        return Path(run_dir).parent if run_dir else None

    def _wandb_failed(self, what: str, err: Exception) -> None:
        sync = f"; `wandb sync {self.wandb_dir}` uploads what was logged" if self.wandb_dir else ""
        _warn(f"wandb {what} failed ({type(err).__name__}: {err}); continuing with local files{sync}")
        self.loggers.pop("wandb", None)

    # ------------------------------------------------------------------ logging
    def log(self, metrics: dict[str, float]) -> None:
        """Append one epoch's metrics to every sink; ``env_steps`` is the step of every logger."""
        clean = {k: (float(v) if isinstance(v, float) or hasattr(v, "item") else v) for k, v in metrics.items()}
        with self.jsonl_path.open("a") as f:
            # NaN/inf are not JSON: written as null so that any JSON reader takes the file
            f.write(
                json.dumps(
                    {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in clean.items()}
                )
                + "\n"
            )
        step = int(clean[STEP_METRIC]) if clean.get(STEP_METRIC) is not None else None
        if "csv" in self.loggers:
            scalars = {k: v for k, v in clean.items() if isinstance(v, int | float)}
            self.loggers["csv"].log_metrics(scalars, step=step)
        if "wandb" in self.loggers:
            try:
                # env_steps rides in the payload: define_metric plots every namespace against it
                self.loggers["wandb"].log_metrics(clean, override_global_step=True)
            except Exception as err:  # noqa: BLE001 - wandb never stops a run
                self._wandb_failed("logging", err)

    def log_image(self, name: str, path: Path, step: int) -> None:
        """Log an image file at ``env_steps = step`` to every logger; never raises.

        wandb: a ``wandb.Image`` under ``viz/<name>``; csv: a ``step,path`` line in
        ``<run>/csv/images/<name>.csv``. The file itself stays where it is.
        """
        path = Path(path)
        if "csv" in self.loggers:
            try:
                index = Path(self.loggers["csv"].experiment.log_dir) / "images" / f"{name}.csv"
                index.parent.mkdir(parents=True, exist_ok=True)
                ref = os.path.relpath(path.resolve(), self.run_dir.resolve())
                with index.open("a") as f:
                    f.write(f"{int(step)},{ref}\n")
            except Exception as err:  # noqa: BLE001 - a figure must never stop a run
                _warn(f"csv image logging failed ({type(err).__name__}: {err}); the file stays in {path.parent}")
        if "wandb" in self.loggers:
            try:
                import wandb

                logger = self.loggers["wandb"]
                if not self._viz_metric_defined:
                    # like the scalar namespaces: the image slider follows env_steps, not wandb's own step
                    logger.experiment.define_metric("viz/*", step_metric=STEP_METRIC)
                    self._viz_metric_defined = True
                payload = {f"viz/{name}": wandb.Image(str(path)), STEP_METRIC: int(step)}
                logger.log_metrics(payload, override_global_step=True)
            except Exception as err:  # noqa: BLE001 - a figure must never stop a run
                _warn(f"wandb image logging failed ({type(err).__name__}: {err}); the file stays in {path.parent}")
        if not self.loggers:
            log.debug("no logger for image %s (%s)", name, path)

    def close(self) -> None:
        """Close the CSV files and finish the wandb run (saying where its data is and how to upload it)."""
        csv_logger = self.loggers.pop("csv", None)
        if csv_logger is not None:
            for f in csv_logger.experiment.files.values():
                f.close()
            csv_logger.experiment.files.clear()
        if "wandb" not in self.loggers:
            return
        where, run_id, run = self.wandb_dir, self.wandb_run_id, self.wandb_run
        self.loggers.pop("wandb")
        try:
            run.finish()
        except Exception as err:  # noqa: BLE001
            _warn(
                f"wandb did not finish cleanly ({err}); local files are complete; "
                f"`wandb sync {where}` uploads the wandb data"
            )
            return
        if self.wandb_mode == "offline" and where is not None:
            # a resumed run leaves one offline folder per session, all with the same run id
            parts = sorted(where.parent.glob(f"offline-run-*-{run_id}")) if run_id else []
            dirs = " ".join(str(p) for p in parts) if len(parts) > 1 else str(where)
            print(f"vds-train: wandb offline run in {where}; upload it with `wandb sync {dirs}`", flush=True)


# ---------------------------------------------------------------------- the factory
def make_metrics_sink(cfg, run_dir: Path, wandb_run_id: str | None = None) -> MetricsSink:
    """The run's metrics sink: ``metrics.jsonl`` plus one torchrl logger per ``cfg.logger.backends`` item.

    ``cfg`` is the composed run config; ``wandb_run_id`` (saved in the checkpoint) makes a resumed
    run continue the same wandb run.
    """
    run_dir = Path(run_dir)
    backends = [str(b) for b in (cfg.logger.get("backends") or [])]
    unknown = sorted(set(backends) - set(BACKENDS))
    if unknown:
        raise ValueError(f"unknown logger.backends {unknown}; choose from {', '.join(BACKENDS)} ([] for none)")
    sink = MetricsSink(run_dir)
    if "csv" in backends:
        from torchrl.record.loggers.csv import CSVLogger

        sink.loggers["csv"] = CSVLogger(exp_name=CSV_DIR, log_dir=str(run_dir))
    if "wandb" in backends:
        started = _start_wandb(wandb_kwargs(cfg, wandb_run_id), run_dir)
        if started is not None:
            sink.loggers["wandb"], sink.wandb_mode = started
    return sink


def _start_wandb(kwargs: dict[str, Any], run_dir: Path):
    """``(WandbLogger, mode)`` with the conventions, online falling back to offline; None if wandb cannot start."""
    kwargs = wandb_conventions(kwargs)
    mode = str(kwargs.pop("mode", "offline"))
    if mode not in WANDB_MODES:
        _warn(f"unknown logger.mode {mode!r} (choose {', '.join(WANDB_MODES)}); using offline")
        mode = "offline"
    # an online run that cannot start is retried offline so that its data can still be synced
    errors = []
    for attempt in [mode] if mode != "online" else ["online", "offline"]:
        try:
            logger = _init_wandb(attempt, dict(kwargs), run_dir)
            break
        except Exception as err:  # noqa: BLE001 - any wandb failure must leave the run going
            errors.append(f"{attempt}: {type(err).__name__}: {err}")
    else:
        _warn(
            f"wandb could not start ({'; '.join(errors)}); metrics go to {run_dir / 'metrics.jsonl'} "
            f"(and any other logger) only; `vds-plot` reads them without wandb"
        )
        return None
    run = logger.experiment
    where = Path(run.dir).parent if getattr(run, "dir", None) else None
    if errors:
        _warn(
            f"wandb could not go online ({errors[0]}); logging offline to {where}. "
            f"Upload later with `wandb sync {where}`"
        )
    elif attempt == "offline":
        log.info("wandb offline run in %s; upload it with `wandb sync %s`", where, where)
    if attempt != "disabled":  # a disabled run has no folder of its own
        _save_resolved_config(run, kwargs.get("config"))
    return logger, attempt


def _init_wandb(mode: str, kwargs: dict[str, Any], run_dir: Path):
    """Start a wandb run through torchrl's ``WandbLogger``; returns the logger or raises."""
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
            save_dir=str(run_dir),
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
        return logger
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


def _save_resolved_config(run, config: dict[str, Any] | None) -> None:
    """Put the resolved config next to wandb's own files, so it travels with ``wandb sync``."""
    if not config or not getattr(run, "dir", None):
        return
    try:
        from omegaconf import OmegaConf

        path = Path(run.dir) / "resolved_config.yaml"
        path.write_text(OmegaConf.to_yaml(OmegaConf.create(config)))
        run.save(str(path), base_path=str(path.parent), policy="now")
    except Exception as err:  # noqa: BLE001
        _warn(f"could not save the resolved config to wandb ({err}); it is in .hydra/ of the run folder")


# ---------------------------------------------------------------------- resume
def _rewrite(path: Path, keep) -> None:
    """Keep the lines of ``path`` for which ``keep(line)`` holds, atomically (a crash leaves the old file)."""
    lines = [line for line in path.read_text().splitlines() if line.strip() and keep(line)]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(line + "\n" for line in lines))
    tmp.replace(path)


def truncate_metric_files(run_dir: Path, epoch: int, env_steps: int) -> None:
    """Drop what was logged after the checkpoint (it is redone on resume).

    ``metrics.jsonl`` keeps the epochs ``<= epoch``; every CSVLogger file (``<run>/csv/**.csv``,
    ``step,value`` lines) keeps the steps ``<= env_steps``.
    """
    run_dir = Path(run_dir)
    jsonl = run_dir / "metrics.jsonl"
    if jsonl.exists():
        _rewrite(jsonl, lambda line: (e := metric_epoch(parse_metric_line(line))) is not None and e <= epoch)
    csv_dir = run_dir / CSV_DIR
    if csv_dir.is_dir():
        for path in sorted(csv_dir.rglob("*.csv")):
            _rewrite(path, lambda line: float(line.split(",", 1)[0]) <= env_steps)

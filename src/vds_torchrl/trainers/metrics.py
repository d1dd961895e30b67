"""Run-folder metric files and the optional wandb sink."""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path
from typing import Any


class MetricsWriter:
    """One JSON object per epoch in ``metrics.jsonl`` (always), plus ``metrics.csv`` and wandb if asked.

    wandb failures (no network, no key, bad project) never stop a run: the error is
    reported once and the local files go on.
    """

    def __init__(self, run_dir: Path, backend: str = "csv", wandb_kwargs: dict[str, Any] | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = self.run_dir / "metrics.jsonl"
        self.csv_path = self.run_dir / "metrics.csv" if backend in ("csv", "wandb") else None
        self._csv_fields: list[str] | None = None
        self.wandb_run = None
        if backend == "wandb":
            self._start_wandb(wandb_kwargs or {})
        elif backend not in ("csv", "none"):
            raise ValueError(f"unknown logger.backend {backend!r}; choose wandb, csv or none")

    def _start_wandb(self, kwargs: dict[str, Any]) -> None:
        try:
            from torchrl.record.loggers import WandbLogger

            mode = kwargs.pop("mode", "offline")
            logger = WandbLogger(
                exp_name=kwargs.pop("name"),
                offline=mode == "offline",
                save_dir=str(self.run_dir),
                project=kwargs.pop("project"),
                mode=mode,
                log_env_packages=False,
                **kwargs,
            )
            run = logger.experiment
            run.define_metric("env_steps")
            run.define_metric("*", step_metric="env_steps")
            self.wandb_logger, self.wandb_run = logger, run
        except Exception as err:  # noqa: BLE001 - any wandb failure must leave the run going
            warnings.warn(f"wandb could not start ({type(err).__name__}: {err}); metrics go to {self.jsonl_path} only")
            self.wandb_run = None

    @property
    def wandb_run_id(self) -> str | None:
        return getattr(self.wandb_run, "id", None)

    def log(self, metrics: dict[str, float]) -> None:
        clean = {k: (float(v) if isinstance(v, float) or hasattr(v, "item") else v) for k, v in metrics.items()}
        with self.jsonl_path.open("a") as f:
            f.write(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in clean.items()}) + "\n")
        if self.csv_path is not None:
            new = self._csv_fields is None
            if new:
                self._csv_fields = list(clean)
            with self.csv_path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=self._csv_fields, extrasaction="ignore")
                if new:
                    w.writeheader()
                w.writerow(clean)
        if self.wandb_run is not None:
            try:
                self.wandb_logger.log_metrics(clean, override_global_step=True)
            except Exception as err:  # noqa: BLE001
                warnings.warn(f"wandb logging failed ({err}); continuing with local files")
                self.wandb_run = None

    def close(self) -> None:
        if self.wandb_run is not None:
            try:
                self.wandb_run.finish()
            except Exception:  # noqa: BLE001
                pass

"""``vds-train``: the Hydra entry point."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from vds_torchrl.config import config_dir, register_configs

log = logging.getLogger("vds_torchrl")

register_configs()


def fail(message: str, status: int = 2) -> None:
    """One line on stderr, no traceback, a non-zero exit status."""
    print(f"vds-train: error: {message}", file=sys.stderr, flush=True)
    sys.exit(status)


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="config")
def train(cfg: DictConfig) -> float:
    """Train one run; returns the final eval success rate (for Hydra sweepers)."""
    from vds_torchrl.errors import ConfigError
    from vds_torchrl.validation import validate_config

    if not cfg.resume:  # before torch is imported: a bad override fails in well under a second
        try:
            validate_config(cfg)
        except ConfigError as err:
            fail(str(err))
    from vds_torchrl.trainers import Interrupted, NonFiniteError, Trainer
    from vds_torchrl.trainers.checkpoint import (
        FILENAME,
        CheckpointError,
        checkpoint_config,
        load_checkpoint,
        resolve_checkpoint,
    )
    from vds_torchrl.viz.callbacks import run_callbacks

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    checkpoint = None
    try:
        if cfg.resume == "auto":
            checkpoint = run_dir / FILENAME if (run_dir / FILENAME).is_file() else None
        elif cfg.resume:
            # continue the original run in its own folder with its own config
            checkpoint = resolve_checkpoint(cfg.resume)
            run_dir = checkpoint.parent
            cfg = checkpoint_config(load_checkpoint(checkpoint), checkpoint)
        trainer = Trainer(cfg, run_dir, callbacks=run_callbacks(cfg))
        if checkpoint is not None:
            trainer.resume_from(checkpoint)
    except (ConfigError, CheckpointError) as err:
        fail(str(err))
    print(
        f"vds-train: run folder {run_dir}" + (f" (resumed at epoch {trainer.epoch})" if checkpoint else ""), flush=True
    )
    try:
        history = trainer.train()
    except (Interrupted, NonFiniteError) as err:
        print(f"vds-train: {err}", file=sys.stderr, flush=True)
        sys.exit(3)
    finally:
        trainer.close()
    final = history[-1]["eval/success_rate"] if history else float("nan")
    print(f"vds-train: done, final eval/success_rate {final:.3f}; metrics in {run_dir / 'metrics.jsonl'}", flush=True)
    return final


def main() -> None:
    train()


if __name__ == "__main__":
    main()

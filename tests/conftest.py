"""Shared fixtures: Hydra config composition and a tiny-run override set."""

from __future__ import annotations

import os
import warnings

import pytest
import torch

# one intra-op thread per process: tests start subprocesses side by side on 2 cores, and
# oversubscribed OpenMP threads slow small-network updates ~10x
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("RL_WARNINGS", "0")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
warnings.filterwarnings("ignore", message=".*AdroitHand.*")
torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))

# a run of a few seconds on any env: 1 epoch of 2 cycles with 2 tiny updates
TINY = ["debug=smoke", "logger=none", "algo.hidden=32"]


def compose_config(overrides: list[str] | None = None):
    """Compose ``conf/config.yaml`` exactly as ``vds-train`` does, without running it."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from vds_torchrl.cli import config_dir
    from vds_torchrl.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides or []))


@pytest.fixture
def compose():
    return compose_config


@pytest.fixture
def tiny():
    """Overrides that shrink any run to seconds."""
    return list(TINY)

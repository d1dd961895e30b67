"""Shared fixtures: Hydra config composition (the package's own helper) and a tiny-run override set."""

from __future__ import annotations

import os
import warnings

import pytest
import torch

from vds_torchrl.config import compose_config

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


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny ops run on one thread (no OpenMP oversubscription on shared 2-core machines); a test
    that changes torch's thread count (``trainer.num_threads``) does not leak it into the next."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def compose():
    return compose_config


@pytest.fixture
def tiny():
    """Overrides that shrink any run to seconds."""
    return list(TINY)

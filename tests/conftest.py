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


@pytest.fixture
def fetch_reach_default_run(tmp_path):
    """The default ``vds-train`` run (FetchReach, 5 epochs of 10 cycles, Baselines schedule) with extra
    overrides: returns the final policy's success on 100 evaluation goals and the per-epoch history.

    ``until=x``: the policy is scored on 100 goals after every epoch and the run stops at the first
    score >= x (the "reaches x within the budget" criterion), returning that score, or the last one."""
    from vds_torchrl.trainers import Trainer

    def run(overrides: list[str], until: float | None = None) -> tuple[float, list[dict]]:
        cfg = compose_config(["logger=none", "trainer.n_test_rollouts=1", "trainer.progress_bar=false", *overrides])
        trainer = Trainer(cfg, tmp_path, callbacks=[])
        assert (trainer.n_epochs, trainer.n_cycles) == (5, 10)  # the task's default budget
        history = []
        while True:
            history += trainer.train(epochs=None if until is None else 1)
            trainer.cfg.trainer.n_test_rollouts = 50  # the policy on 100 goals (training never reads eval)
            success, _ = trainer.evaluate()
            trainer.cfg.trainer.n_test_rollouts = 1
            if trainer.epoch == trainer.n_epochs or (until is not None and success >= until):
                break
        trainer.close()
        assert history[-1]["env_steps"] == trainer.epoch * 10 * 2 * 50
        return success, history

    return run


def _without_timings(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in m.items() if not k.startswith("time/") and not k.endswith("_ms")} for m in history]


@pytest.fixture
def without_timings():
    """Metric histories without wall-clock figures (``time/*``, ``*_ms``), so that two runs that
    should be identical (resume against an uninterrupted run, same seed twice) compare with ``==``."""
    return _without_timings

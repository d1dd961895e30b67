"""Long learning checks (``nox -s slow``): the Baselines HER curve on FetchPush."""

from __future__ import annotations

import pytest

from vds_torchrl.trainers.trainer import Trainer


@pytest.mark.slow
def test_fetch_push_her_reaches_half_success_by_250k_steps(compose, tmp_path):
    """HER, Baselines schedule, 2 envs: eval success >= 0.5 by 250k env steps (50 epochs)."""
    cfg = compose(["env=fetch_push", "logger=csv", "trainer.n_epochs=50", "trainer.progress_bar=false", "seed=0"])
    history = Trainer(cfg, tmp_path).train()
    assert history[-1]["env_steps"] == 250_000
    assert max(h["eval/success_rate"] for h in history[-5:]) >= 0.5, [h["eval/success_rate"] for h in history]


@pytest.mark.slow
def test_maze_a_her_learns(compose, tmp_path):
    cfg = compose(["env=maze_a", "logger=none", "trainer.n_epochs=20", "trainer.progress_bar=false"])
    history = Trainer(cfg, tmp_path).train()
    assert max(h["eval/success_rate"] for h in history) >= 0.5

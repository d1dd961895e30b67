"""``trainer.compile``: compiled loss forwards equal eager ones, and a failed compile falls back to eager."""

from __future__ import annotations

import logging

import pytest
import torch

from vds_torchrl.modules.compile import CompiledOrEager
from vds_torchrl.trainers import Trainer

VDS_TINY = ["curriculum=vds_light", "curriculum.ensemble_n_batches=2", "curriculum.ensemble_batch_size=16"]


def _broken_compile(fn, **kwargs):
    def compiled(*args, **kw):
        raise RuntimeError("InvalidCxxCompiler: no working C++ compiler found\nfull log ...")

    return compiled


def test_fallback_warns_once_and_returns_the_eager_result(monkeypatch, caplog):
    monkeypatch.setattr(torch, "compile", _broken_compile)
    calls = []
    wrapped = CompiledOrEager(lambda x: calls.append(x) or x * 2, True, torch.device("cpu"), "test fn")
    assert wrapped.is_compiled
    with caplog.at_level(logging.WARNING):
        assert wrapped(3) == 6 and wrapped(4) == 8
    assert not wrapped.is_compiled and calls == [3, 4]
    warnings = [r.getMessage() for r in caplog.records if "torch.compile failed" in r.getMessage()]
    assert len(warnings) == 1 and "InvalidCxxCompiler" in warnings[0] and "\n" not in warnings[0]


def test_disabled_never_calls_torch_compile(monkeypatch):
    monkeypatch.setattr(torch, "compile", lambda *a, **k: pytest.fail("torch.compile called with enabled=False"))
    assert CompiledOrEager(lambda x: x + 1, False, torch.device("cpu"), "f")(1) == 2


def _epoch(compose, tiny, tmp_path, *overrides):
    cfg = compose([*tiny, "env=maze_a", *VDS_TINY, *overrides])
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    metrics = trainer.train()[-1]
    return trainer, {k: v for k, v in metrics.items() if not k.startswith("time/") and "proposal_ms" not in k}


def test_a_failed_compile_trains_exactly_like_eager(compose, tiny, tmp_path, monkeypatch):
    _, eager = _epoch(compose, tiny, tmp_path / "eager")
    monkeypatch.setattr(torch, "compile", _broken_compile)
    trainer, fallback = _epoch(compose, tiny, tmp_path / "fallback", "trainer.compile=true")
    assert not trainer.agent._losses.is_compiled and not trainer.curriculum._losses.is_compiled
    assert fallback == eager


def test_compiled_updates_match_eager(compose, tiny, tmp_path, monkeypatch):
    """The compiled agent and ensemble updates compute what eager ones do (fp32, same seed), each
    compiled once: a recompile (the DDPG loss once traced its network views' deepcopies, recompiling
    to dynamo's limit) raises here, which the fallback would turn into an eager run."""
    eager_trainer, eager = _epoch(compose, tiny, tmp_path / "eager")
    monkeypatch.setattr(torch._dynamo.config, "error_on_recompile", True)
    trainer, compiled = _epoch(compose, tiny, tmp_path / "compiled", "trainer.compile=true")
    assert trainer.agent._losses.is_compiled and trainer.curriculum._losses.is_compiled  # no silent fallback
    assert compiled.keys() == eager.keys()
    for key in eager:
        assert compiled[key] == pytest.approx(eager[key], rel=1e-4, abs=1e-5), key
    for a, b in zip(trainer.agent.actor.parameters(), eager_trainer.agent.actor.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)

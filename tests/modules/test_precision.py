"""Mixed precision (``trainer.precision``): bf16 matrix products, fp32 weights, optimizer state and losses."""

from __future__ import annotations

import pytest
import torch

from vds_torchrl.modules.precision import resolve_precision
from vds_torchrl.trainers import Trainer


@pytest.mark.parametrize(
    ("precision", "amx", "device", "expected"),
    [
        ("fp32", True, "cpu", None),
        ("bf16", False, "cpu", torch.bfloat16),
        ("auto", True, "cpu", torch.bfloat16),
        ("auto", False, "cpu", None),
        ("auto", False, "cuda:8.0", torch.bfloat16),  # A100 and later: bf16 tensor cores
        ("auto", False, "cuda:7.0", None),  # V100 (T4: 7.5): no bf16 matrix units
    ],
)
def test_precision_choice(monkeypatch, precision, amx, device, expected):
    """``auto`` is bf16 on Ampere-or-later GPUs and on CPUs with AMX or AVX512-BF16, fp32 elsewhere."""
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: amx)
    device, _, capability = device.partition(":")
    if capability:
        major, minor = map(int, capability.split("."))
        monkeypatch.setattr(torch.cuda, "get_device_capability", lambda device=None: (major, minor))
    autocast = resolve_precision(precision, torch.device(device))
    assert autocast.dtype == expected and autocast.device_type == device


@pytest.mark.parametrize("fast", [True, False])
def test_bf16_on_a_cpu_without_bf16_hardware_warns(monkeypatch, caplog, fast):
    """Emulated bf16 was 10-20x slower than fp32 on an AVX2-only CPU: asking for it there says so."""
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: fast)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: fast)
    with caplog.at_level("WARNING", logger="vds_torchrl"):
        assert resolve_precision("bf16", torch.device("cpu")).dtype == torch.bfloat16
    warned = [r.getMessage() for r in caplog.records if "emulates bf16" in r.getMessage()]
    assert bool(warned) != fast and all("trainer.precision=auto" in m for m in warned)


def _filled_trainer(compose, tiny, tmp_path, precision, curriculum="uniform"):
    cfg = compose([*tiny, "env=maze_a", f"curriculum={curriculum}", f"trainer.precision={precision}", "seed=1"])
    trainer = Trainer(cfg, tmp_path / precision, callbacks=[])
    trainer.store(trainer.collect())
    return trainer


def test_bf16_update_keeps_fp32_state_and_changes_only_rounding(compose, tiny, tmp_path):
    """Same weights, same batch: the bf16 update's losses are fp32 tensors close to, but not equal
    to, the fp32 update's (so autocast really ran), and every weight and Adam moment stays fp32."""
    fp32 = _filled_trainer(compose, tiny, tmp_path, "fp32")
    bf16 = _filled_trainer(compose, tiny, tmp_path, "bf16")
    bf16.agent.load_state_dict(fp32.agent.state_dict())
    torch.manual_seed(0)
    batch = fp32.replay.sample()
    losses = {name: t.agent.update(batch.clone()) for name, t in (("fp32", fp32), ("bf16", bf16))}
    for key in ("loss_critic", "loss_actor", "q_mean"):
        a, b = losses["fp32"][key], losses["bf16"][key]
        assert b.dtype == torch.float32
        assert not torch.equal(a, b)
        torch.testing.assert_close(b, a, rtol=0.05, atol=0.01)
    for name, p in bf16.agent.loss.named_parameters():
        assert p.dtype == torch.float32, name
    for optim in (bf16.agent.actor_optim, bf16.agent.critic_optim):
        for state in optim.state.values():
            assert state["exp_avg"].dtype == state["exp_avg_sq"].dtype == torch.float32


def test_bf16_vds_proposal_and_ensemble_update(compose, tiny, tmp_path):
    """The VDS path in bf16: disagreement comes out fp32, the ensemble trains, a run finishes."""
    trainer = _filled_trainer(compose, tiny, tmp_path, "bf16", curriculum="vds")
    transform = trainer.curriculum.transform
    assert transform.autocast.dtype == torch.bfloat16
    obs = trainer.base_env.reset().get(trainer.keys.observation)
    goal = transform.propose(obs, transform.sample_candidates(16))
    assert goal.dtype == torch.float32 and goal.shape == (obs.shape[0], 2)
    stats = trainer.curriculum.train_cycle(trainer.replay)
    assert torch.isfinite(torch.tensor(stats["ensemble_loss"]))
    (metrics,) = trainer.train()
    assert torch.isfinite(torch.tensor([metrics["train/loss_critic"], metrics["curriculum/ensemble_loss"]])).all()

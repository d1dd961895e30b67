"""Running normaliser of Baselines HER."""

from __future__ import annotations

import torch

from vds_torchrl.modules.normalizer import ObsGoalNormalizer, RunningNormalizer


def test_running_stats_match_batch_stats():
    norm = RunningNormalizer(3, eps=0.01, clip=5.0)
    data = torch.randn(1000, 3) * torch.tensor([2.0, 0.5, 0.001]) + torch.tensor([1.0, -2.0, 3.0])
    for chunk in data.split(100):
        norm.update(chunk)
    torch.testing.assert_close(norm.mean, data.double().mean(0).float(), rtol=1e-5, atol=1e-5)
    std = data.double().std(0, unbiased=False).clamp_min(0.01).float()
    torch.testing.assert_close(norm.std, std, rtol=1e-4, atol=1e-5)
    assert norm.std[2] == 0.01  # eps floors a near-constant feature


def test_output_clipped():
    norm = RunningNormalizer(1, clip=5.0)
    norm.update(torch.zeros(10, 1))
    assert norm(torch.tensor([[1e6]])).item() == 5.0


def test_obs_goal_concat_and_obs_clip():
    norm = ObsGoalNormalizer(2, 1, clip_obs=200.0)
    out = norm(torch.tensor([[1e5, 0.0]]), torch.tensor([[0.5]]))
    assert out.shape == (1, 3)
    # raw observations are clipped to +-200 before normalising (then to +-5)
    assert out[0, 0].item() == 5.0

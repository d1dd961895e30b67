"""Baselines' exploration: a uniform random action with probability random_eps (0.3), else the
policy's action plus Gaussian noise of std noise_eps * max_u (0.2 max_u), clipped to the bounds.

The random rows are found exactly, without assuming an order of random draws: run the module
twice from the same seed on two different input actions. A random row ignores its input, so it
comes out identical in both runs; a Gaussian row is input + noise, so it differs by the input
shift. (This only assumes the module's random draws do not depend on the input *values*.)
Fixed seeds; each bound states its false-alarm rate for an arbitrary seed and its margin against
the swapped settings (random_eps = 0.2, noise_eps = 0.3) that ``tests/mutants.py`` applies.
"""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from vds_torchrl.keys import DEFAULT_KEYS
from vds_torchrl.modules.exploration import EpsilonGaussianExploration

N, ACT_DIM = 100_000, 4
MAX_U = 2.0  # not 1, so a missing max_u factor shows
SHIFT = 0.05 * MAX_U  # the second run's input action


def explore(module, action: torch.Tensor, seed: int) -> torch.Tensor:
    torch.manual_seed(seed)
    td = TensorDict({DEFAULT_KEYS.action: action.clone()}, batch_size=action.shape[:1])
    out = module(td)
    assert out is td  # perturbed in place
    return td.get(DEFAULT_KEYS.action)


def split_rows(module, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Output for a zero input, output for a SHIFT input, and which rows were random."""
    zero = torch.zeros(N, ACT_DIM)
    a0, a1 = explore(module, zero, seed), explore(module, zero + SHIFT, seed)
    same = a0 == a1
    random_row = same.all(-1)
    # one coin per row (Baselines): a row is random or Gaussian in all its coordinates; a Gaussian
    # coordinate comes out the same in both runs only where both were clipped to the same bound
    assert not (same & (a0.abs() < MAX_U))[~random_row].any()
    # Gaussian rows add noise to the input: the shift passes through (clipped coordinates aside)
    g0, g1 = a0[~random_row], a1[~random_row]
    inside = (g0.abs() < MAX_U) & (g1.abs() < MAX_U)
    torch.testing.assert_close(g1[inside] - g0[inside], torch.full_like(g1[inside], SHIFT), atol=1e-6, rtol=0)
    return a0, a1, random_row


def check_baselines_exploration(module) -> None:
    """Share of random rows ~ 0.3, Gaussian std ~ 0.2 max_u, random rows uniform on [-max_u, max_u]."""
    a0, a1, random_row = split_rows(module, seed=123)
    assert (a0.abs() <= MAX_U).all() and (a1.abs() <= MAX_U).all()

    # random rows ~ Binomial(N, 0.3): sd of the share sqrt(0.21 / N) = 0.00145; the bound 0.008 is
    # 5.5 sd (two-sided false alarm 4e-8); random_eps = 0.2 sits 69 sd away
    share = random_row.double().mean().item()
    assert abs(share - 0.3) < 0.008, f"share of random actions {share:.4f}, expected 0.3"

    # Gaussian rows with a zero input are the noise itself, unclipped (the bounds are 5 sd away:
    # P(clip) = 6e-7 per coordinate). n = 0.7 N * 4 = 280000 values: sd of the sample std
    # 0.2 / sqrt(2n) = 2.7e-4 (relative to max_u); the bound 0.003 is 11 sd (false alarm < 1e-25);
    # noise_eps = 0.3 sits 370 sd away
    noise = a0[~random_row] / MAX_U
    std, mean = noise.double().std().item(), noise.double().mean().item()
    assert abs(std - 0.2) < 0.003, f"Gaussian noise std {std:.4f} max_u, expected 0.2"
    assert abs(mean) < 5 * 0.2 / noise.numel() ** 0.5, f"Gaussian noise mean {mean:.5f} max_u"

    # random coordinates uniform on [-max_u, max_u]: 20 bins, Pearson chi-square with 19 df, critical
    # value 51.4 at 1 - 1e-4; and they reach both bounds (n ~ 120000: min/max within 1e-3 max_u,
    # failing with probability exp(-120000 * 5e-4) = 1e-26 per end)
    u = a0[random_row].flatten() / MAX_U
    counts = torch.histc(u, bins=20, min=-1.0, max=1.0).double()
    expected = u.numel() / 20
    stat = ((counts - expected) ** 2 / expected).sum().item()
    assert stat < 51.4, f"random actions are not uniform on [-max_u, max_u]: chi2 = {stat:.1f}, df = 19"
    assert u.min() < -0.999 and u.max() > 0.999


def test_default_settings_are_baselines():
    module = EpsilonGaussianExploration(MAX_U)
    check_baselines_exploration(module)
    assert (module.random_eps, module.noise_eps) == (0.3, 0.2)


def test_keyword_settings():
    check_baselines_exploration(EpsilonGaussianExploration(MAX_U, noise_eps=0.2, random_eps=0.3))


def test_settings_are_told_apart():
    """The checks above see a change of either setting: the swapped pair fails them."""
    swapped = EpsilonGaussianExploration(MAX_U, noise_eps=0.3, random_eps=0.2)
    with pytest.raises(AssertionError, match="share of random actions"):
        check_baselines_exploration(swapped)
    _, _, random_row = split_rows(swapped, seed=5)
    assert abs(random_row.double().mean().item() - 0.2) < 0.008
    a0, _, random_row = split_rows(EpsilonGaussianExploration(MAX_U, noise_eps=0.3, random_eps=0.3), seed=5)
    assert abs((a0[~random_row] / MAX_U).double().std().item() - 0.3) < 0.003


def test_the_agent_explores_with_the_configured_settings():
    """``DDPGAgent.from_config`` hands cfg.algo.exploration (0.3 random, 0.2 noise) to the module."""
    from vds_torchrl.algorithms.ddpg import DDPGAgent
    from vds_torchrl.config import compose_config
    from vds_torchrl.envs.factory import make_env

    cfg = compose_config(["env=maze_a", "algo.hidden=16"])
    env = make_env(cfg.env.id, num_envs=2, seed=0)
    agent = DDPGAgent.from_config(cfg.algo, env, gamma=0.98, device=torch.device("cpu"))
    (module,) = [m for m in agent.explore_policy.modules() if isinstance(m, EpsilonGaussianExploration)]
    assert module.max_action == env.max_action
    module.max_action = MAX_U  # the maze's max_u is 1; the checks use 2
    check_baselines_exploration(module)


def test_actions_stay_within_bounds():
    """Inputs anywhere in [-max_u, max_u] (the bounds included) come out within them; noise is clipped."""
    module = EpsilonGaussianExploration(MAX_U)
    torch.manual_seed(0)
    action = (torch.rand(N, ACT_DIM) * 2 - 1) * MAX_U
    action[:100] = MAX_U
    action[100:200] = -MAX_U
    out = explore(module, action, seed=1)
    assert out.shape == action.shape and out.dtype == action.dtype
    assert (out.abs() <= MAX_U).all()
    # clipping, not squashing: Gaussian noise pushes ~half the boundary inputs onto the bound itself
    assert (out == MAX_U).sum() > 100 and (out == -MAX_U).sum() > 100


def test_zero_and_full_settings():
    action = (torch.rand(1000, ACT_DIM) * 2 - 1) * MAX_U
    assert torch.equal(explore(EpsilonGaussianExploration(MAX_U, noise_eps=0.0, random_eps=0.0), action, 0), action)
    full = EpsilonGaussianExploration(MAX_U, noise_eps=0.0, random_eps=1.0)
    assert torch.equal(explore(full, action, 0), explore(full, -action, 0))  # every row ignores its input

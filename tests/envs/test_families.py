"""Goal families must reproduce the real gymnasium-robotics reward / success exactly."""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from typing import Any

import gymnasium
import gymnasium_robotics
import numpy as np
import pytest
import torch

from vds_torchrl.envs.families import (
    DistanceThresholdFamily,
    GoalFamily,
    HandManipulateFamily,
    family_from_gym_env,
)
from vds_torchrl.envs.registry import ENVS, EnvFamily
from vds_torchrl.errors import ConfigError

gymnasium.register_envs(gymnasium_robotics)

ENV_IDS = [spec.id for _, spec in ENVS.items() if spec.family is EnvFamily.robotics]
N_SAMPLES = 2048
N_RESETS = 4


class EnvCase:
    """One real env, its family and a few real desired goals."""

    def __init__(self, env_id: str) -> None:
        self.env_id = env_id
        self.env = gymnasium.make(env_id)
        self.unwrapped: Any = self.env.unwrapped
        self.family = family_from_gym_env(self.unwrapped)
        self.goals = np.stack([self.env.reset(seed=s)[0]["desired_goal"] for s in range(N_RESETS)]).astype(np.float64)
        self.rng = np.random.default_rng(zlib.crc32(env_id.encode()))


@pytest.fixture(scope="module", params=ENV_IDS)
def case(request: pytest.FixtureRequest) -> Iterator[EnvCase]:
    c = EnvCase(request.param)
    yield c
    c.env.close()


def _radii(rng: np.random.Generator, n: int, threshold: float, lo: float, hi: float) -> np.ndarray:
    """Errors log-uniform in [lo, hi] * threshold; 20% within 1% and 10% within 1e-5 of the threshold.

    The 1e-5 band is below float32 resolution of the distance, so it only passes if the family
    computes in float64 like the env.
    """
    r = threshold * 10.0 ** rng.uniform(lo, hi, size=n)
    kind = rng.random(n)
    near, very_near = kind < 0.2, (kind >= 0.2) & (kind < 0.3)
    r[near] = threshold * rng.uniform(0.99, 1.01, size=int(near.sum()))
    r[very_near] = threshold * rng.uniform(1 - 1e-5, 1 + 1e-5, size=int(very_near.sum()))
    return r


def _unit(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    v = rng.normal(size=(n, d))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _quat_mul(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    w0, x0, y0, z0 = np.moveaxis(q0, -1, 0)
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    return np.stack(
        [
            w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
            w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 + y0 * w1 + z0 * x1 - x0 * z1,
            w0 * z1 + z0 * w1 + x0 * y1 - y0 * x1,
        ],
        axis=-1,
    )


def _sample_pairs(c: EnvCase, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(achieved, desired) float32 pairs around real goals, spanning both sides of the thresholds."""
    rng, fam = c.rng, c.family
    desired = c.goals[rng.integers(len(c.goals), size=n)].copy()
    achieved = desired.copy()
    if isinstance(fam, DistanceThresholdFamily):
        r = _radii(rng, n, fam.distance_threshold, -1.0, 1.0)
        achieved += _unit(rng, n, fam.goal_dim) * r[:, None]
    else:
        assert isinstance(fam, HandManipulateFamily)
        r_pos = _radii(rng, n, fam.distance_threshold, -1.0, 1.0)
        achieved[:, :3] += _unit(rng, n, 3) * r_pos[:, None]
        # rotate the desired quaternion by a known angle about a random axis
        angle = _radii(rng, n, fam.rotation_threshold, -1.0, 0.5)
        noise = np.concatenate(
            [np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * _unit(rng, n, 3)],
            -1,
        )
        achieved[:, 3:] = _quat_mul(noise, desired[:, 3:])
        kind = rng.random(n)
        # far: uniformly random unit quaternions
        far = kind < 0.1
        achieved[far, 3:] = _unit(rng, int(far.sum()), 4)
        # q and -q are the same rotation, but the env's 2*arccos(w) treats -q as ~2*pi away
        flip = (kind >= 0.1) & (kind < 0.15)
        achieved[flip, 3:] *= -1.0
        # non-unit quaternions: the env does not normalise, neither may the family
        scale = (kind >= 0.15) & (kind < 0.2)
        achieved[scale, 3:] *= rng.uniform(0.9, 1.1, size=(int(scale.sum()), 1))
    # cast to float32 first so torch (float32 in) and the env (float64 in) see the same numbers
    return achieved.astype(np.float32), desired.astype(np.float32)


def _env_reference(c: EnvCase, achieved: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(reward, success) from the env itself on a flat [N, goal_dim] float64 batch."""
    u = c.unwrapped
    ag, g = achieved.astype(np.float64), desired.astype(np.float64)
    if getattr(u, "ignore_z_target_rotation", False):
        # upstream's batched ignore-z path does `euler_a[2] = euler_b[2]`, which overwrites batch
        # row 2 rather than the z column, so only single-goal calls have the intended semantics
        reward = np.array([u.compute_reward(a, b, None) for a, b in zip(ag, g)])
        success = np.array([u._is_success(a, b) for a, b in zip(ag, g)])
    else:
        reward = u.compute_reward(ag, g, None)
        success = u._is_success(ag, g)
    return np.asarray(reward, dtype=np.float32), np.asarray(success).astype(bool)


def _family_outputs(fam: GoalFamily, achieved: np.ndarray, desired: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    ag = torch.as_tensor(achieved, dtype=torch.float32)
    g = torch.as_tensor(desired, dtype=torch.float32)
    return fam.reward(ag, g), fam.success(ag, g)


def test_family_type(case: EnvCase) -> None:
    u, fam = case.unwrapped, case.family
    assert fam.goal_dim == u.observation_space["desired_goal"].shape[-1]
    if case.env_id.startswith("HandManipulate"):
        assert isinstance(fam, HandManipulateFamily)
        assert (fam.target_position, fam.target_rotation) == (
            u.target_position,
            u.target_rotation,
        )
        assert fam.ignore_z_target_rotation == u.ignore_z_target_rotation
        assert fam.rotation_threshold == u.rotation_threshold
    else:
        assert isinstance(fam, DistanceThresholdFamily)
    assert fam.distance_threshold == u.distance_threshold


def test_matches_env_exactly(case: EnvCase) -> None:
    achieved, desired = _sample_pairs(case, N_SAMPLES)
    ref_reward, ref_success = _env_reference(case, achieved, desired)
    reward, success = _family_outputs(case.family, achieved, desired)

    assert reward.dtype == torch.float32 and reward.shape == (N_SAMPLES,)
    assert success.dtype == torch.bool and success.shape == (N_SAMPLES,)
    np.testing.assert_array_equal(reward.numpy(), ref_reward)
    np.testing.assert_array_equal(success.numpy(), ref_success)
    # both classes must be well represented, or the equality above says little
    frac = ref_success.mean()
    assert 0.05 < frac < 0.95, f"{case.env_id}: success fraction {frac:.3f}"


def test_batch_shape_2d(case: EnvCase) -> None:
    achieved, desired = _sample_pairs(case, 32)
    # the env's quat_mul only handles 1-d/2-d arrays, so the reference is computed flat
    ref_reward, ref_success = _env_reference(case, achieved, desired)
    dim = case.family.goal_dim
    reward, success = _family_outputs(case.family, achieved.reshape(4, 8, dim), desired.reshape(4, 8, dim))
    assert reward.shape == (4, 8) and success.shape == (4, 8)
    np.testing.assert_array_equal(reward.numpy(), ref_reward.reshape(4, 8))
    np.testing.assert_array_equal(success.numpy(), ref_success.reshape(4, 8))


def test_unsupported_env_raises_a_config_error_naming_the_fix() -> None:
    # ConfigError: vds-train shows it as one line (a newly registered env without a goal family)
    env = gymnasium.make("CartPole-v1")
    try:
        with pytest.raises(ConfigError, match="unsupported env CartPoleEnv.*add its family to envs/families.py"):
            family_from_gym_env(env.unwrapped)
    finally:
        env.close()


def test_dense_reward_env_raises() -> None:
    env = gymnasium.make("FetchReachDense-v4")
    try:
        with pytest.raises(ConfigError, match="sparse"):
            family_from_gym_env(env.unwrapped)
    finally:
        env.close()

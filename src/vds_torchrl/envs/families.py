"""Goal families: the vectorised goal-space functions of one kind of env.

A family knows how to compute, in torch and for any batch shape, the sparse reward
and the success flag of (achieved_goal, desired_goal) pairs exactly as the env's own
``compute_reward`` does. HER relabelling and the curriculum only ever talk to a family,
never to a simulator.
"""

from __future__ import annotations

import abc

import torch

from vds_torchrl.errors import ConfigError


class GoalFamily(abc.ABC):
    """Vectorised reward/success of a goal-conditioned env family.

    ``achieved`` and ``desired`` have shape ``[..., goal_dim]``; results have shape ``[...]``.
    """

    goal_dim: int

    @abc.abstractmethod
    def success(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Boolean success flag, shape ``[...]``."""

    def reward(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Sparse reward, 0 on success and -1 otherwise (float32, shape ``[...]``)."""
        return self.success(achieved, desired).to(torch.float32) - 1.0


class DistanceThresholdFamily(GoalFamily):
    """Success when the Euclidean distance is below a threshold (Fetch, HandReach, mazes)."""

    def __init__(self, goal_dim: int, distance_threshold: float) -> None:
        self.goal_dim = goal_dim
        self.distance_threshold = distance_threshold

    def success(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        # float64 so the threshold comparison matches the float64 simulator exactly
        d = torch.linalg.vector_norm(achieved.double() - desired.double(), dim=-1)
        return d < self.distance_threshold

    def reward(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        # the envs use -(d > thr) for the reward and (d < thr) for success; they differ at d == thr
        d = torch.linalg.vector_norm(achieved.double() - desired.double(), dim=-1)
        return -(d > self.distance_threshold).to(torch.float32)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(goal_dim={self.goal_dim}, distance_threshold={self.distance_threshold})"


class InclusiveDistanceFamily(DistanceThresholdFamily):
    """Success at distance ``<=`` the threshold, for reward and success alike (gymnasium-robotics mazes).

    AntMaze's reward is ``d <= 0.45`` and its ``info["success"]`` too, so unlike Fetch the two
    never differ; the project's convention maps the env's 0/1 reward to -1/0.
    """

    def success(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        d = torch.linalg.vector_norm(achieved.double() - desired.double(), dim=-1)
        return d <= self.distance_threshold


# --- shadow-hand manipulate envs -------------------------------------------------------
#
# The helpers below are torch ports of gymnasium_robotics.utils.rotations (1.4.2). They keep
# the upstream operation order term for term (no fused/reordered sums) so that, in float64,
# the results round exactly like the numpy code and threshold comparisons agree bit for bit.

# upstream: np.finfo(np.float64).eps and 4 * eps (rotations._FLOAT_EPS / _EPS4)
_FLOAT_EPS = torch.finfo(torch.float64).eps
_EPS4 = _FLOAT_EPS * 4.0


def _quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def _quat_mul(q0: torch.Tensor, q1: torch.Tensor) -> torch.Tensor:
    w0, x0, y0, z0 = q0.unbind(-1)
    w1, x1, y1, z1 = q1.unbind(-1)
    w = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
    x = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
    y = w0 * y1 + y0 * w1 + z0 * x1 - x0 * z1
    z = w0 * z1 + z0 * w1 + x0 * y1 - y0 * x1
    return torch.stack([w, x, y, z], dim=-1)


def _quat2euler(quat: torch.Tensor) -> torch.Tensor:
    """``rotations.quat2euler`` = ``mat2euler(quat2mat(q))``, fused but with the same arithmetic."""
    w, x, y, z = quat.unbind(-1)
    # explicit left-to-right sum: numpy's add.reduce over 4 elements is sequential
    nq = w * w + x * x + y * y + z * z
    s = 2.0 / nq
    X, Y, Z = x * s, y * s, z * s
    wX, wY, wZ = w * X, w * Y, w * Z
    xX, xY, xZ = x * X, x * Y, x * Z
    yY, yZ, zZ = y * Y, y * Z, z * Z
    # quat2mat falls back to the identity for (near-)zero quaternions
    valid = nq > _FLOAT_EPS
    one, zero = torch.ones_like(nq), torch.zeros_like(nq)
    m00 = torch.where(valid, 1.0 - (yY + zZ), one)
    m01 = torch.where(valid, xY - wZ, zero)
    m02 = torch.where(valid, xZ + wY, zero)
    m10 = torch.where(valid, xY + wZ, zero)
    m11 = torch.where(valid, 1.0 - (xX + zZ), one)
    m12 = torch.where(valid, yZ - wX, zero)
    m22 = torch.where(valid, 1.0 - (xX + yY), one)

    # mat2euler
    cy = torch.sqrt(m22 * m22 + m12 * m12)
    condition = cy > _EPS4
    ez = torch.where(condition, -torch.atan2(m01, m00), -torch.atan2(-m10, m11))
    ey = -torch.atan2(-m02, cy)
    ex = torch.where(condition, -torch.atan2(m12, m22), zero)
    return torch.stack([ex, ey, ez], dim=-1)


def _euler2quat(euler: torch.Tensor) -> torch.Tensor:
    ai, aj, ak = euler[..., 2] / 2, -euler[..., 1] / 2, euler[..., 0] / 2
    si, sj, sk = torch.sin(ai), torch.sin(aj), torch.sin(ak)
    ci, cj, ck = torch.cos(ai), torch.cos(aj), torch.cos(ak)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    w = cj * cc + sj * ss
    x = cj * cs - sj * sc
    y = -(cj * ss + sj * cc)
    z = cj * sc - sj * cs
    return torch.stack([w, x, y, z], dim=-1)


class HandManipulateFamily(GoalFamily):
    """Shadow-hand manipulate envs (Block / Egg / Pen): goal = position (3) + quaternion wxyz (4).

    Success is ``d_pos < distance_threshold and d_rot < rotation_threshold``, where ``d_pos``
    is the Euclidean position error (0 when ``target_position == "ignore"``) and ``d_rot`` the
    angle ``2 * arccos(clip(w))`` of ``q_achieved * conj(q_desired)`` (0 when
    ``target_rotation == "ignore"``). With ``ignore_z_target_rotation`` (the Pen envs) the
    achieved quaternion first gets the desired goal's Euler z angle (xyz convention).

    Mirrors ``BaseManipulateEnv._goal_distance`` / ``_is_success`` / sparse ``compute_reward`` of
    gymnasium-robotics 1.4.2 *per sample*. Note: upstream's batched ignore-z path writes
    ``euler_a[2] = euler_b[2]``, which on a ``[N, 3]`` array overwrites batch row 2 instead of
    the z column, so batched upstream calls on Pen envs are wrong; this class implements the
    intended (single-goal) semantics for every batch element.
    """

    goal_dim = 7

    def __init__(
        self,
        target_position: str,
        target_rotation: str,
        ignore_z_target_rotation: bool,
        distance_threshold: float = 0.01,
        rotation_threshold: float = 0.1,
    ) -> None:
        if target_position not in ("random", "fixed", "ignore"):
            raise ValueError(f"unknown target_position {target_position!r}")
        if target_rotation not in ("xyz", "z", "parallel", "fixed", "ignore"):
            raise ValueError(f"unknown target_rotation {target_rotation!r}")
        self.target_position = target_position
        self.target_rotation = target_rotation
        self.ignore_z_target_rotation = bool(ignore_z_target_rotation)
        self.distance_threshold = float(distance_threshold)
        self.rotation_threshold = float(rotation_threshold)

    def goal_distance(self, achieved: torch.Tensor, desired: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Position error and rotation angle, both float64 of shape ``[...]``."""
        if achieved.shape[-1] != 7 or desired.shape[-1] != 7:
            raise ValueError(
                f"expected goals of shape [..., 7], got {tuple(achieved.shape)} and {tuple(desired.shape)}"
            )
        # float64 so threshold comparisons match the float64 numpy env
        a, b = torch.broadcast_tensors(achieved.double(), desired.double())
        d_pos = torch.zeros_like(a[..., 0])
        d_rot = torch.zeros_like(a[..., 0])
        if self.target_position != "ignore":
            dx, dy, dz = (a[..., :3] - b[..., :3]).unbind(-1)
            # explicit sum in numpy's order (np.linalg.norm = sqrt(add.reduce(x*x)))
            d_pos = torch.sqrt(dx * dx + dy * dy + dz * dz)
        if self.target_rotation != "ignore":
            quat_a, quat_b = a[..., 3:], b[..., 3:]
            if self.ignore_z_target_rotation:
                # give the achieved rotation the desired Euler z so only x/y rotation errors count
                euler_a = _quat2euler(quat_a)
                euler_b = _quat2euler(quat_b)
                euler_a = torch.cat([euler_a[..., :2], euler_b[..., 2:]], dim=-1)
                quat_a = _euler2quat(euler_a)
            quat_diff = _quat_mul(quat_a, _quat_conjugate(quat_b))
            d_rot = 2 * torch.arccos(torch.clamp(quat_diff[..., 0], -1.0, 1.0))
        return d_pos, d_rot

    def success(self, achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        d_pos, d_rot = self.goal_distance(achieved, desired)
        return (d_pos < self.distance_threshold) & (d_rot < self.rotation_threshold)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(target_position={self.target_position!r}, "
            f"target_rotation={self.target_rotation!r}, "
            f"ignore_z_target_rotation={self.ignore_z_target_rotation}, "
            f"distance_threshold={self.distance_threshold}, rotation_threshold={self.rotation_threshold})"
        )


def family_from_gym_env(unwrapped_env: object) -> GoalFamily:
    """Build the goal family of a gymnasium-robotics env from the env's own attributes.

    Supports the Fetch envs (3-d goals), HandReach (15-d) and the HandManipulate* envs (7-d),
    mujoco and mujoco-py variants alike, sparse reward only (the family's reward is sparse, so a
    dense env would silently disagree). A wrapper is accepted too and unwrapped first.

    Raises:
        ConfigError: for any other env, or a non-sparse reward type (a ``ValueError``; ``vds-train``
            shows it in one line, naming the fix).
    """
    # lazy import: gymnasium-robotics (and mujoco) is only needed when building from a real env
    from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv, MujocoPyFetchEnv
    from gymnasium_robotics.envs.shadow_dexterous_hand.manipulate import (
        MujocoManipulateEnv,
        MujocoPyManipulateEnv,
    )
    from gymnasium_robotics.envs.shadow_dexterous_hand.reach import (
        MujocoHandReachEnv,
        MujocoPyHandReachEnv,
    )

    fetch_types = (MujocoFetchEnv, MujocoPyFetchEnv)
    reach_types = (MujocoHandReachEnv, MujocoPyHandReachEnv)
    manipulate_types = (MujocoManipulateEnv, MujocoPyManipulateEnv)

    env = getattr(unwrapped_env, "unwrapped", unwrapped_env)
    name = type(env).__name__
    if not isinstance(env, fetch_types + reach_types + manipulate_types):
        # ConfigError (not TypeError): one error type for "this env can't be served", as for reward_type
        raise ConfigError(  # noqa: TRY004
            f"unsupported env {name}: goal families exist for the gymnasium-robotics Fetch, HandReach and "
            "HandManipulate envs; for another env add its family to envs/families.py or subclass "
            "RoboticsGoalEnv with a _make_family hook (as envs/ant_maze.py does)"
        )
    reward_type = getattr(env, "reward_type", None)
    if reward_type != "sparse":
        raise ConfigError(
            f"{name}: only sparse-reward envs are supported, got reward_type={reward_type!r}; "
            "use the env id without 'Dense'"
        )

    family: GoalFamily
    if isinstance(env, fetch_types):
        family = DistanceThresholdFamily(3, float(env.distance_threshold))
    elif isinstance(env, reach_types):
        family = DistanceThresholdFamily(15, float(env.distance_threshold))
    else:
        family = HandManipulateFamily(
            target_position=env.target_position,
            target_rotation=env.target_rotation,
            ignore_z_target_rotation=env.ignore_z_target_rotation,
            distance_threshold=env.distance_threshold,
            rotation_threshold=env.rotation_threshold,
        )

    # cross-check against the env's declared goal space where it has one
    space = getattr(env, "observation_space", None)
    try:
        declared = space["desired_goal"].shape[-1]  # type: ignore[index]
    except (KeyError, TypeError, AttributeError):
        declared = None
    if declared is not None and declared != family.goal_dim:
        raise ValueError(
            f"{name}: desired_goal has dim {declared}, but {type(family).__name__} expects {family.goal_dim}"
        )
    return family

"""Sizes a component needs, read from a goal env's TorchRL specs (not from env attributes)."""

from __future__ import annotations

from dataclasses import dataclass

from torchrl.envs import EnvBase

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys


@dataclass(frozen=True)
class GoalEnvDims:
    """Observation, goal and action sizes and the action bound of a goal env."""

    observation: int
    goal: int
    action: int
    max_action: float

    @classmethod
    def from_env(cls, env: EnvBase, keys: GoalKeys = DEFAULT_KEYS) -> GoalEnvDims:
        obs_spec = env.observation_spec
        action_spec = env.full_action_spec[keys.action]
        return cls(
            observation=int(obs_spec[keys.observation].shape[-1]),
            goal=int(obs_spec[keys.desired_goal].shape[-1]),
            action=int(action_spec.shape[-1]),
            max_action=float(action_spec.space.high.reshape(-1)[0]),
        )

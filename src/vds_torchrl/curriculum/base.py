"""Goal curricula: where the training goals of each episode come from.

A curriculum wraps the *training* env (evaluation envs stay on the env's own uniform
goals) and may learn from the replay buffer once per cycle. The RL algorithm never sees
it: it only sees the goals in the collected episodes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the registry imports this module; reading it must not import torch
    from torchrl.envs import EnvBase


class Curriculum:
    """Base class: the uniform curriculum (HER baseline) — the env's own goals, unchanged."""

    name = "uniform"

    def wrap_env(self, env: EnvBase) -> EnvBase:
        """Return the training env with this curriculum's goal proposal attached."""
        return env

    def observe(self, rollout) -> None:
        """See the cycle's finished training episodes ``[num_envs, T]`` (before they are stored)."""

    def train_cycle(self, replay) -> dict[str, float]:
        """Learn from the replay buffer once per cycle; returns metrics to log."""
        return {}

    def epoch_metrics(self) -> dict[str, float]:
        """Metrics of the goals proposed since the last call (``curriculum/*``)."""
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class UniformCurriculum(Curriculum):
    """Training goals from the env's own goal sampler (standard HER)."""


def make_uniform_curriculum(cfg, **components) -> UniformCurriculum:
    """The ``uniform`` registry entry: needs none of the agent's components."""
    return UniformCurriculum()

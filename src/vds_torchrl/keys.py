"""Tensordict keys shared by every component.

Components take a :class:`GoalKeys` instance (default :data:`DEFAULT_KEYS`) instead of
string literals, so a user whose env writes e.g. ``("obs", "state")`` changes one object.
"""

from __future__ import annotations

import dataclasses

from tensordict.utils import NestedKey


@dataclasses.dataclass(frozen=True)
class GoalKeys:
    """Names of the entries of a goal-conditioned tensordict."""

    observation: NestedKey = "observation"
    achieved_goal: NestedKey = "achieved_goal"
    desired_goal: NestedKey = "desired_goal"
    is_success: NestedKey = "is_success"
    action: NestedKey = "action"
    reward: NestedKey = "reward"
    done: NestedKey = "done"
    terminated: NestedKey = "terminated"
    truncated: NestedKey = "truncated"
    # network inputs/outputs written by the modules
    state_action_value: NestedKey = "state_action_value"
    normalized_input: NestedKey = "normalized_obs_goal"

    def set_keys(self, **kwargs: NestedKey) -> GoalKeys:
        """Return a copy with some keys renamed (like torchrl's ``set_keys``)."""
        unknown = set(kwargs) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(
                f"unknown key names {sorted(unknown)}; valid: {[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **kwargs)


DEFAULT_KEYS = GoalKeys()

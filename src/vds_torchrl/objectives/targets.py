"""The clipped TD(0) target that the HER losses share (DDPG, TD3, SAC), and the mixin that installs it."""

from __future__ import annotations

from torchrl.objectives.value import TD0Estimator

from vds_torchrl.keys import GoalKeys


def return_range(gamma: float, clip_return: bool) -> tuple[float, float]:
    """``[-1/(1-gamma), 0]``: the returns of rewards in {-1, 0} (unbounded when ``clip_return`` is off)."""
    if clip_return:
        return -1.0 / (1.0 - gamma), 0.0
    return -float("inf"), float("inf")


class ClippedTD0Estimator(TD0Estimator):
    """TD(0) target ``r + gamma * (1 - terminated) * V(s')`` clipped to ``clip_range``.

    ``V(s')`` is the estimator's ``value_network`` (DDPG: ``Q'(s', pi'(s'))``) or, without one,
    the ``("next", value)`` entry the loss wrote (TD3: the smoothed twin-min target; SAC: the
    soft value). With rewards in {-1, 0} the true return lies in ``[-1/(1-gamma), 0]``;
    clipping the target there is Baselines HER's ``clip_return``. Only ``terminated`` masks the
    bootstrap, so a time-limit truncation still bootstraps.
    """

    def __init__(self, *, clip_range: tuple[float, float], **kwargs) -> None:
        super().__init__(**kwargs)
        self.clip_range = (float(clip_range[0]), float(clip_range[1]))

    def value_estimate(self, tensordict, target_params=None, next_value=None, **kwargs):
        target = super().value_estimate(tensordict, target_params=target_params, next_value=next_value, **kwargs)
        return target.clamp(*self.clip_range)


class HERTargetMixin:
    """What the HER losses (DDPG, TD3, SAC) add to their torchrl loss alike: the project's key names,
    the action-L2 weight and the clipped TD(0) estimator. Put it before the torchrl class in the bases.

    ``_bootstrap_network()`` is the estimator's ``V(s')``: ``None`` when the loss writes
    ``("next", value)`` itself (TD3, SAC); DDPG returns its target actor-critic.
    """

    def _set_her_target(
        self, keys: GoalKeys, gamma: float, clip_return: bool, action_l2: float, *, with_action_key: bool = True
    ) -> None:
        self.keys = keys
        self.action_l2 = action_l2
        self.gamma_value = gamma
        self.clip_range = return_range(gamma, clip_return)
        names = {"reward": keys.reward, "done": keys.done, "terminated": keys.terminated}
        names["state_action_value"] = keys.state_action_value
        if with_action_key:  # DDPGLoss has no action key of its own
            names["action"] = keys.action
        self.set_keys(**names)
        self.make_value_estimator()

    def _bootstrap_network(self):
        return None

    def make_value_estimator(self, value_type=None, **hyperparams):
        self._value_estimator = ClippedTD0Estimator(
            gamma=self.gamma_value, value_network=self._bootstrap_network(), clip_range=self.clip_range
        )
        self._forward_value_estimator_keys()
        return self

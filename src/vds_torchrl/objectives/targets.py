"""The clipped TD(0) target that the HER losses share (DDPG, TD3, SAC)."""

from __future__ import annotations

from torchrl.objectives.value import TD0Estimator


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

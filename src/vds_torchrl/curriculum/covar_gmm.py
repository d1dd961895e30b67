"""Covar-GMM (Moulin-Frier et al. 2014): goals from Gaussians whose return grows with time.

Every ``fit_every`` episodes, GMMs with ``gmm_min_components`` to ``gmm_max_components``
Gaussians are fitted on the last ``fit_window`` points ``(goal, time, return)`` and the best
by AIC is kept; time is the episode's position in that window, scaled to ``[0, 1)`` (the
authors' time within the batch of ``fit_every`` episodes when ``fit_window == fit_every``).
A Gaussian's learning progress is the time/return covariance of its covariance matrix
(negative values count 0, or its absolute value with ``absolute_lp``); Gaussians are chosen
in proportion to it. Random goals, the bootstrap and the fit schedule are those of ALP-GMM
(:class:`~vds_torchrl.curriculum.alp_gmm.GMMTeacher`).
"""

from __future__ import annotations

import numpy as np

from vds_torchrl.curriculum.alp_gmm import GMMTeacher, gmm_settings, state_array, state_tensor
from vds_torchrl.curriculum.teacher import BoxTeacherCurriculum
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

#: salt of the teacher's random stream (:func:`~vds_torchrl.curriculum.teacher.teacher_rng`)
COVAR_GMM_SALT = 1_002


class CovarGMMTeacher(GMMTeacher):
    """Covar-GMM: a GMM over ``(goal, time, return)``, Gaussians chosen by their time/return covariance.

    Args:
        dim, rng, **settings: those of :class:`~vds_torchrl.curriculum.alp_gmm.GMMTeacher`.
        absolute_lp: rank by ``|cov(time, return)|`` (progress or forgetting) instead of the
            original's positive covariance only.
    """

    def __init__(self, dim: int, rng: np.random.Generator, *, absolute_lp: bool = False, **settings) -> None:
        super().__init__(dim, rng, **settings)
        self.absolute_lp = bool(absolute_lp)
        self._points = np.empty((0, self.dim))  # the last fit_window episodes only: a fit needs no more
        self._returns = np.empty(0)

    def _append(self, points: np.ndarray, returns: np.ndarray) -> None:
        self._points = np.concatenate([self._points, points])[-self.fit_window :]
        self._returns = np.concatenate([self._returns, returns])[-self.fit_window :]

    def _fit_data(self) -> np.ndarray:
        n = len(self._returns)
        time = np.arange(n, dtype=np.float64) / n  # oldest 0, newest (n - 1) / n
        return np.concatenate([self._points, time[:, None], self._returns[:, None]], axis=1)

    def _component_progress(self) -> np.ndarray:
        covariance = self.covariances[:, self.dim, self.dim + 1]  # cov(time, return) of each Gaussian
        return np.abs(covariance) if self.absolute_lp else np.clip(covariance, 0.0, None)

    def metrics(self) -> dict[str, float]:
        mean = float(self._returns.mean()) if len(self._returns) else 0.0
        return {**super().metrics(), "return_mean": mean}

    def state_dict(self) -> dict:
        return {**super().state_dict(), "points": state_tensor(self._points), "returns": state_tensor(self._returns)}

    def load_state_dict(self, state: dict) -> None:
        self._points = state_array(state["points"]).reshape(-1, self.dim)
        self._returns = state_array(state["returns"])
        super().load_state_dict(state)


def make_covar_gmm_curriculum(cfg, env, *, device="cpu", keys: GoalKeys = DEFAULT_KEYS, **_) -> BoxTeacherCurriculum:
    """Covar-GMM in the env's goal box, settings from ``cfg.curriculum`` (checked at start)."""
    c = cfg.curriculum

    def make_teacher(dim, rng):
        return CovarGMMTeacher(dim, rng, absolute_lp=bool(c.absolute_lp), **gmm_settings(c))

    return BoxTeacherCurriculum.in_goal_box(cfg, env, COVAR_GMM_SALT, make_teacher, keys=keys, device=device)

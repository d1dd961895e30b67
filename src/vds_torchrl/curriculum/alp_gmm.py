"""ALP-GMM (Portelas et al. 2019): goals from Gaussians of high absolute learning progress.

Every finished episode gets an absolute learning progress (ALP): ``|return - return of the
nearest earlier goal|``. Every ``fit_every`` episodes, GMMs with ``gmm_min_components`` to
``gmm_max_components`` Gaussians are fitted on the last ``fit_window`` points ``(goal, ALP)``
and the best by AIC is kept. A goal is uniform in the box with probability ``random_ratio``
(always during the first ``bootstrap_episodes`` and before the first fit); otherwise a
Gaussian is picked in proportion to the ALP coordinate of its mean, and its goal coordinates
are drawn and clipped to the box. Defaults follow the authors' TeachMyAgent code.

:class:`GMMTeacher` holds what ALP-GMM and Covar-GMM (:mod:`vds_torchrl.curriculum.covar_gmm`)
share: the fit schedule, the AIC model choice, sampling, density and the mixture's state.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from scipy.spatial import cKDTree
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from vds_torchrl.curriculum.teacher import BoxTeacher, BoxTeacherCurriculum
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

#: salt of the teacher's random stream (:func:`~vds_torchrl.curriculum.teacher.teacher_rng`)
ALP_GMM_SALT = 1_001


def state_tensor(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.array(array, dtype=np.float64))  # a copy: later appends must not alias it


def state_array(tensor: torch.Tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float64)


def gmm_settings(c) -> dict:
    """The :class:`GMMTeacher` arguments from a ``cfg.curriculum`` node."""
    return {
        "random_ratio": float(c.random_ratio),
        "bootstrap_episodes": int(c.bootstrap_episodes),
        "fit_every": int(c.fit_every),
        "fit_window": int(c.fit_window),
        "min_components": int(c.gmm_min_components),
        "max_components": int(c.gmm_max_components),
    }


class GMMTeacher(BoxTeacher):
    """A box teacher that samples goals from a GMM refitted on its recent episodes.

    Subclasses say what a fit sees (:meth:`_append`, :meth:`_fit_data`: goal coordinates
    first, then their own columns) and how much progress each Gaussian promises
    (:meth:`_component_progress`); goals come from the Gaussians' goal marginals.

    Args:
        dim: box dimension d.
        rng: the only source of randomness (sklearn gets seeds drawn from it).
        random_ratio: share of uniform goals once the mixture is in use.
        bootstrap_episodes: first episodes with uniform goals only.
        fit_every: episodes between fits.
        fit_window: most recent episodes a fit uses.
        min_components, max_components: GMM sizes tried; the lowest AIC wins.
    """

    def __init__(
        self,
        dim: int,
        rng: np.random.Generator,
        *,
        random_ratio: float = 0.2,
        bootstrap_episodes: int = 250,
        fit_every: int = 250,
        fit_window: int = 250,
        min_components: int = 2,
        max_components: int = 10,
    ) -> None:
        super().__init__(dim, rng)
        self.random_ratio, self.bootstrap_episodes = float(random_ratio), int(bootstrap_episodes)
        self.fit_every, self.fit_window = int(fit_every), int(fit_window)
        self.min_components, self.max_components = int(min_components), int(max_components)
        self.episodes = 0  # episodes seen by update()
        self.fits = 0  # mixtures fitted so far
        self.sampled, self.sampled_uniform = 0, 0  # goals drawn since the last fit, uniform ones among them
        self.weights: np.ndarray | None = None  # [K] of the fitted mixture (None: no fit yet)
        self.means: np.ndarray | None = None  # [K, D] over the fit's columns
        self.covariances: np.ndarray | None = None  # [K, D, D]
        self.choice: np.ndarray | None = None  # [K] probability of drawing from each Gaussian
        self._goal_chol: np.ndarray | None = None  # [K, d, d] Cholesky factors of the goal marginals

    # ------------------------------------------------------------------ subclass hooks
    def _append(self, points: np.ndarray, returns: np.ndarray) -> None:
        """Record episodes (in order) in the history a fit reads."""
        raise NotImplementedError

    def _fit_data(self) -> np.ndarray:
        """``[n, D]`` rows a fit uses (the last ``fit_window`` episodes), goal coordinates first."""
        raise NotImplementedError

    def _component_progress(self) -> np.ndarray:
        """``[K]`` non-negative progress of each fitted Gaussian (the choice is proportional to it)."""
        raise NotImplementedError

    def _max_chunk(self) -> float:
        """Most episodes :meth:`_append` may take at once."""
        return math.inf

    # ------------------------------------------------------------------ learning
    def update(self, points: np.ndarray, returns: np.ndarray, success: np.ndarray) -> None:
        points = np.asarray(points, dtype=np.float64).reshape(-1, self.dim)
        returns = np.asarray(returns, dtype=np.float64).reshape(-1)
        start = 0
        while start < len(points):
            # cut the batch where a fit is due, so each fit sees exactly the window an
            # episode-by-episode teacher would (the authors fit at multiples of fit_every)
            stop = min(len(points), start + self.fit_every - self.episodes % self.fit_every, start + self._max_chunk())
            self._append(points[start:stop], returns[start:stop])
            self.episodes += stop - start
            if self.episodes % self.fit_every == 0 and self.episodes >= self.bootstrap_episodes:
                self._fit(self._fit_data())
            start = stop

    def _fit(self, data: np.ndarray) -> None:
        n = len(data)
        if n < 2:
            return
        seed = int(self.rng.integers(2**31 - 1))  # one seed for every size tried, as the authors do
        best, best_aic = None, math.inf
        with warnings.catch_warnings():
            # 1 EM init on a few hundred points often stops at max_iter; the fit is still usable
            warnings.simplefilter("ignore", ConvergenceWarning)
            for k in range(min(self.min_components, n), min(self.max_components, n) + 1):
                gmm = GaussianMixture(k, covariance_type="full", n_init=1, random_state=seed)
                try:
                    gmm.fit(data)
                except ValueError:  # a singular component (goals piled on the box edge): try other sizes
                    continue
                aic = gmm.aic(data)
                if math.isfinite(aic) and aic < best_aic:
                    best, best_aic = gmm, aic
        if best is None:  # no size could be fitted: keep the previous mixture
            return
        self._set_mixture(best.weights_, best.means_, best.covariances_)
        self.fits += 1
        self.sampled, self.sampled_uniform = 0, 0

    def _set_mixture(self, weights: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> None:
        d = self.dim
        self.weights, self.means, self.covariances = (
            np.array(a, dtype=np.float64) for a in (weights, means, covariances)
        )
        # goals come from each Gaussian's goal marginal: N(mean[:d], cov[:d, :d]), the same law as
        # drawing the whole vector and dropping the extra columns
        self._goal_chol = np.linalg.cholesky(self.covariances[:, :d, :d])
        progress = np.clip(self._component_progress(), 0.0, None)
        total = progress.sum()
        # no Gaussian shows progress: any of them, as the authors' proportional choice does
        self.choice = progress / total if total > 0 else np.full(len(progress), 1.0 / len(progress))

    # ------------------------------------------------------------------ proposing
    @property
    def active(self) -> bool:
        """Whether goals come from the mixture (past the bootstrap, after a fit)."""
        return self.weights is not None and self.episodes >= self.bootstrap_episodes

    def sample(self, n: int) -> np.ndarray:
        d = self.dim
        if not self.active:
            self.sampled, self.sampled_uniform = self.sampled + n, self.sampled_uniform + n
            return self.rng.random((n, d))
        uniform = self.rng.random((n, d))
        is_uniform = self.rng.random(n) < self.random_ratio
        component = self.rng.choice(len(self.choice), size=n, p=self.choice)
        noise = self.rng.standard_normal((n, d))
        drawn = self.means[component, :d] + np.einsum("nij,nj->ni", self._goal_chol[component], noise)
        self.sampled, self.sampled_uniform = self.sampled + n, self.sampled_uniform + int(is_uniform.sum())
        return np.where(is_uniform[:, None], uniform, np.clip(drawn, 0.0, 1.0))

    def density(self, points: np.ndarray) -> np.ndarray:
        """``random_ratio`` + ``(1 - random_ratio)`` x the progress-weighted goal marginal (1 before the mixture).

        The mass clipping moves onto the box's faces is not shown: this is the density inside.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, self.dim)
        if not self.active:
            return np.ones(len(points))
        d = self.dim
        inv = np.linalg.inv(self._goal_chol)  # [K, d, d]
        z = np.einsum("kij,mkj->mki", inv, points[:, None, :] - self.means[None, :, :d])  # [m, K, d]
        log_norm = np.log(np.diagonal(self._goal_chol, axis1=1, axis2=2)).sum(-1) + 0.5 * d * math.log(2 * math.pi)
        mixture = np.exp(-0.5 * (z**2).sum(-1) - log_norm) @ self.choice
        return self.random_ratio + (1.0 - self.random_ratio) * mixture

    # ------------------------------------------------------------------ reporting and state
    def metrics(self) -> dict[str, float]:
        share = self.sampled_uniform / self.sampled if self.sampled else (self.random_ratio if self.active else 1.0)
        return {
            "gmm_components": float(0 if self.weights is None else len(self.weights)),
            "gmm_fits": float(self.fits),
            "uniform_share": float(share),
            "top_progress": float(self._component_progress().max()) if self.weights is not None else 0.0,
        }

    def state_dict(self) -> dict:
        mixture = None
        if self.weights is not None:
            mixture = {
                "weights": state_tensor(self.weights),
                "means": state_tensor(self.means),
                "covariances": state_tensor(self.covariances),
            }
        return {
            "episodes": self.episodes,
            "fits": self.fits,
            "sampled": self.sampled,
            "sampled_uniform": self.sampled_uniform,
            "mixture": mixture,
        }

    def load_state_dict(self, state: dict) -> None:
        self.episodes, self.fits = int(state["episodes"]), int(state["fits"])
        self.sampled, self.sampled_uniform = int(state["sampled"]), int(state["sampled_uniform"])
        mixture = state["mixture"]
        if mixture is None:
            self.weights = self.means = self.covariances = self.choice = self._goal_chol = None
        else:
            self._set_mixture(
                state_array(mixture["weights"]), state_array(mixture["means"]), state_array(mixture["covariances"])
            )


class ALPGMMTeacher(GMMTeacher):
    """ALP-GMM: a GMM over ``(goal, ALP)``, Gaussians chosen in proportion to their mean ALP.

    The ALP of an episode is ``|return - return of the nearest earlier goal|`` over all
    earlier episodes (0 while there are at most 5 of them). Nearest neighbours come from a
    KD-tree over the history, rebuilt every :attr:`KNN_BUFFER` episodes, plus a brute-force
    search of the newer ones. Arguments: those of :class:`GMMTeacher`.
    """

    KNN_BUFFER = 500  # episodes between KD-tree rebuilds (the authors' buffer size)
    MIN_HISTORY = 6  # earlier episodes needed before an ALP is measured (the authors' "> 5")

    def __init__(self, dim: int, rng: np.random.Generator, **settings) -> None:
        super().__init__(dim, rng, **settings)
        self._points = np.empty((0, self.dim))  # [capacity, d]; rows [:size] hold every episode's goal
        self._returns = np.empty(0)
        self._alps = np.empty(0)
        self._tree, self._tree_size = None, 0  # the tree indexes the first _tree_size episodes

    def _max_chunk(self) -> int:
        # the brute-force part then stays below KNN_BUFFER x 2 KNN_BUFFER distances
        return self.KNN_BUFFER - (self.episodes - self._tree_size)

    def _alp(self, points: np.ndarray, returns: np.ndarray) -> np.ndarray:
        """ALP of new episodes; each one's neighbour may be any earlier episode, this batch's included."""
        n, size, first = len(points), self.episodes, self._tree_size
        nearest_dist, nearest_return = np.full(n, np.inf), np.zeros(n)
        if self._tree is not None:
            nearest_dist, index = self._tree.query(points, k=1)
            nearest_return = self._returns[index]
        candidates = np.concatenate([self._points[first:size], points])
        candidate_returns = np.concatenate([self._returns[first:size], returns])
        dist = np.sqrt(((points[:, None, :] - candidates[None]) ** 2).sum(-1))  # [n, tail + n]
        tail = size - first
        earlier = np.arange(tail + n)[None, :] < (tail + np.arange(n))[:, None]  # batch row j sees batch rows < j
        dist = np.where(earlier, dist, np.inf)
        best = dist.argmin(1)
        best_dist = dist[np.arange(n), best]
        closer = best_dist < nearest_dist  # ties go to the older (tree) episode
        nearest_return = np.where(closer, candidate_returns[best], nearest_return)
        alp = np.abs(returns - nearest_return)
        alp[size + np.arange(n) < self.MIN_HISTORY] = 0.0
        return alp

    def _append(self, points: np.ndarray, returns: np.ndarray) -> None:
        alp = self._alp(points, returns)
        size, n = self.episodes, len(points)
        if size + n > len(self._returns):  # capacity doubling keeps appends amortised O(1)
            capacity = max(size + n, 2 * len(self._returns), 64)
            self._points = np.concatenate([self._points[:size], np.empty((capacity - size, self.dim))])
            self._returns = np.concatenate([self._returns[:size], np.empty(capacity - size)])
            self._alps = np.concatenate([self._alps[:size], np.empty(capacity - size)])
        self._points[size : size + n], self._returns[size : size + n], self._alps[size : size + n] = (
            points,
            returns,
            alp,
        )
        if size + n - self._tree_size >= self.KNN_BUFFER:
            self._build_tree(size + n)

    def _build_tree(self, size: int) -> None:
        self._tree_size = size
        self._tree = cKDTree(self._points[:size]) if size else None

    def _fit_data(self) -> np.ndarray:
        lo, hi = max(0, self.episodes - self.fit_window), self.episodes
        return np.concatenate([self._points[lo:hi], self._alps[lo:hi, None]], axis=1)

    def _component_progress(self) -> np.ndarray:
        return np.clip(self.means[:, self.dim], 0.0, None)  # the ALP coordinate of each mean

    def metrics(self) -> dict[str, float]:
        window = self._alps[max(0, self.episodes - self.fit_window) : self.episodes]
        return {**super().metrics(), "alp_mean": float(window.mean()) if len(window) else 0.0}

    def state_dict(self) -> dict:
        size = self.episodes
        return {
            **super().state_dict(),
            "points": state_tensor(self._points[:size]),
            "returns": state_tensor(self._returns[:size]),
            "alps": state_tensor(self._alps[:size]),
            # the tree's extent decides which of two equidistant neighbours is found: resume it as it was
            "tree_size": self._tree_size,
        }

    def load_state_dict(self, state: dict) -> None:
        self._points = state_array(state["points"]).reshape(-1, self.dim)
        self._returns, self._alps = state_array(state["returns"]), state_array(state["alps"])
        super().load_state_dict(state)
        self._build_tree(int(state["tree_size"]))


def make_alp_gmm_curriculum(cfg, env, *, device="cpu", keys: GoalKeys = DEFAULT_KEYS, **_) -> BoxTeacherCurriculum:
    """ALP-GMM in the env's goal box, settings from ``cfg.curriculum`` (checked at start)."""
    settings = gmm_settings(cfg.curriculum)
    return BoxTeacherCurriculum.in_goal_box(
        cfg, env, ALP_GMM_SALT, lambda dim, rng: ALPGMMTeacher(dim, rng, **settings), keys=keys, device=device
    )

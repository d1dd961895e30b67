"""RIAC (Baranes & Oudeyer 2009): split the goal box into regions by learning progress, sample by it.

Robust Intelligent Adaptive Curiosity as TeachMyAgent implements it (``teachers/algos/riac.py``,
with its three "additional tricks"), in the unit box of the env's goal space:

* every leaf region keeps a window of its last ``max_points`` (goal, return) pairs; its
  absolute learning progress (ALP) is ``|mean(newer half) - mean(older half)|`` of that window;
* a full leaf is split: ``split_attempts`` random (dimension, threshold) cuts whose children
  both have sides ``>= min_fraction`` of the box and at least ``max_points / 20`` of the
  points; the one maximising ``|ALP(child 1) - ALP(child 2)|`` is kept and the points go to
  the children. With no valid cut the oldest quarter of the window is dropped instead;
* sampling: with probability ``random_ratio`` a uniform goal of the box, otherwise a leaf
  with probability proportional to its ALP (uniform over leaves while all are 0), then a
  uniform goal inside it.

Differences from TeachMyAgent, on purpose: only leaves are sampled (its option
``sampling_in_leaves_only``; its default also samples the parent regions, whose windows
overlap their children's), there is no third "mutate the worst goal of a region" mode (10%
there; its share goes to the ALP mode), and the split score is the plain ALP difference (its
``len(sub_reg1) * len(sub_reg2)`` factor is the constant 4, the length of a ``[returns,
tasks]`` pair, so this is what it computes). Cuts are drawn among the dimensions that can
still be cut, uniformly over the thresholds that give valid children: TeachMyAgent draws
them anywhere and rejects the invalid ones, which has the same law given validity but wastes
attempts.
"""

from __future__ import annotations

import numpy as np
import torch

from vds_torchrl.curriculum.teacher import BoxTeacher, BoxTeacherCurriculum
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

__all__ = ["RIACTeacher", "make_riac_curriculum", "window_alp"]

RIAC_SALT = 1_003  # the teacher's random stream, apart from every other curriculum's


def window_alp(returns: np.ndarray) -> float:
    """ALP of a window of returns, oldest first: ``|mean(newer half) - mean(older half)|`` (0 below 3 points)."""
    if len(returns) <= 2:  # TeachMyAgent: too few points to tell progress from noise
        return 0.0
    half = len(returns) // 2  # an odd window's older half has the extra point, as in TeachMyAgent
    return float(abs(returns[-half:].mean() - returns[:-half].mean()))


class RIACTeacher(BoxTeacher):
    """RIAC goal teacher: regions of ``[0, 1]^dim`` split by, and sampled by, absolute learning progress.

    Args:
        dim: box dimension.
        rng: the only source of randomness.
        random_ratio: share of goals drawn uniformly from the whole box.
        max_points: (goal, return) pairs a leaf holds; a leaf this full is split.
        split_attempts: random cuts tried per split, the best one kept.
        min_fraction: smallest side of a child, as a fraction of the box's side, per dimension.
        discard_ratio: share of the oldest pairs a leaf drops when no cut is valid.
    """

    def __init__(
        self,
        dim: int,
        rng: np.random.Generator,
        random_ratio: float = 0.2,
        max_points: int = 200,
        split_attempts: int = 50,
        min_fraction: float = 1 / 6,
        discard_ratio: float = 0.25,
    ) -> None:
        super().__init__(dim, rng)
        self.random_ratio, self.max_points = float(random_ratio), int(max_points)
        self.split_attempts, self.min_fraction = int(split_attempts), float(min_fraction)
        self.discard_ratio = float(discard_ratio)
        # TeachMyAgent's trick 1: both children hold a share of the parent's points, so their ALPs mean something
        self.min_points = max(1.0, self.max_points / 20)
        # leaves: bounds [L, dim], and per leaf its window of points [k, dim] and returns [k], oldest first
        self.low, self.high = np.zeros((1, self.dim)), np.ones((1, self.dim))
        self.points: list[np.ndarray] = [np.zeros((0, self.dim))]
        self.returns: list[np.ndarray] = [np.zeros(0)]
        self.alp = np.zeros(1)
        self.splits = 0

    # ------------------------------------------------------------------ regions
    @property
    def num_regions(self) -> int:
        return len(self.low)

    def leaf_of(self, points: np.ndarray) -> np.ndarray:
        """Index of the leaf holding each point ``[m, dim]`` (points are clipped to the box)."""
        x = np.clip(points, 0.0, 1.0)[:, None, :]
        # a cut at t puts x < t in the lower child and x >= t in the upper one; the box's upper face is closed
        inside = (x >= self.low) & ((x < self.high) | (self.high >= 1.0))
        return inside.all(-1).argmax(-1)

    def leaf_probabilities(self) -> np.ndarray:
        """Probability of each leaf in the ALP mode: proportional to ALP, uniform while all ALPs are 0."""
        total = self.alp.sum()
        if total <= 0:
            return np.full(self.num_regions, 1.0 / self.num_regions)
        return self.alp / total

    def _add(self, leaf: int, point: np.ndarray, ret: float) -> None:
        self.points[leaf] = np.concatenate([self.points[leaf], point[None]])[-self.max_points :]
        self.returns[leaf] = np.append(self.returns[leaf], ret)[-self.max_points :]
        self.alp[leaf] = window_alp(self.returns[leaf])
        if len(self.returns[leaf]) >= self.max_points:
            self._split(leaf)

    def _split(self, leaf: int) -> None:
        """Split a full leaf by its best valid cut; with none, drop the oldest pairs (TeachMyAgent's trick 3)."""
        low, high = self.low[leaf].copy(), self.high[leaf].copy()  # copies: the leaf's row is rewritten below
        pts, ret = self.points[leaf], self.returns[leaf]
        margin = self.min_fraction  # the box's side is 1
        cuttable = np.flatnonzero(high - low >= 2 * margin)
        best, best_score = None, -1.0
        for _ in range(self.split_attempts if len(cuttable) else 0):
            d = int(cuttable[self.rng.integers(len(cuttable))])
            t = float(self.rng.uniform(low[d] + margin, high[d] - margin))
            lower = pts[:, d] < t
            if min(lower.sum(), (~lower).sum()) < self.min_points:
                continue
            score = abs(window_alp(ret[lower]) - window_alp(ret[~lower]))
            if score > best_score:
                best, best_score = (d, t, lower), score
        if best is None:
            keep = len(ret) - int(self.max_points * self.discard_ratio)
            self.points[leaf], self.returns[leaf] = pts[-keep:], ret[-keep:]
            self.alp[leaf] = window_alp(self.returns[leaf])
            return
        d, t, lower = best
        upper_low, lower_high = low.copy(), high.copy()
        upper_low[d] = lower_high[d] = t
        # the lower child takes the leaf's index, the upper one is appended: the other leaves keep theirs
        self.high[leaf] = lower_high
        self.low, self.high = np.concatenate([self.low, upper_low[None]]), np.concatenate([self.high, high[None]])
        self.points[leaf], self.returns[leaf] = pts[lower], ret[lower]
        self.points.append(pts[~lower])
        self.returns.append(ret[~lower])
        self.alp = np.append(self.alp, window_alp(ret[~lower]))
        self.alp[leaf] = window_alp(ret[lower])
        self.splits += 1

    # ------------------------------------------------------------------ teacher interface
    def sample(self, n: int) -> np.ndarray:
        # every draw is made for all n goals, whichever mode each takes: the stream's use depends on n only
        uniform = self.rng.random((n, self.dim))
        random_mode = self.rng.random(n) < self.random_ratio
        leaf = self.rng.choice(self.num_regions, size=n, p=self.leaf_probabilities())
        in_leaf = self.low[leaf] + self.rng.random((n, self.dim)) * (self.high - self.low)[leaf]
        return np.where(random_mode[:, None], uniform, in_leaf)

    def update(self, points: np.ndarray, returns: np.ndarray, success: np.ndarray) -> None:
        # one episode at a time, in order: a split changes which leaf the next episodes go to
        points = np.clip(np.asarray(points, dtype=np.float64).reshape(-1, self.dim), 0.0, 1.0)
        returns = np.asarray(returns, dtype=np.float64).reshape(-1)
        for point, ret in zip(points, returns):
            self._add(int(self.leaf_of(point[None])[0]), point, float(ret))

    def density(self, points: np.ndarray) -> np.ndarray:
        """The sampling density: ``random_ratio`` (uniform part) + ALP-mode probability of the leaf / its volume."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, self.dim)
        volume = np.prod(self.high - self.low, axis=-1)
        per_leaf = self.leaf_probabilities() / volume
        return self.random_ratio + (1.0 - self.random_ratio) * per_leaf[self.leaf_of(points)]

    def metrics(self) -> dict[str, float]:
        return {"regions": float(self.num_regions), "max_alp": float(self.alp.max()), "splits": float(self.splits)}

    def state_dict(self) -> dict:
        return {
            "low": torch.as_tensor(self.low),
            "high": torch.as_tensor(self.high),
            "points": [torch.as_tensor(p) for p in self.points],
            "returns": [torch.as_tensor(r) for r in self.returns],
            "splits": self.splits,
        }

    def load_state_dict(self, state: dict) -> None:
        self.low = state["low"].double().numpy().copy()
        self.high = state["high"].double().numpy().copy()
        self.points = [p.double().numpy().reshape(-1, self.dim).copy() for p in state["points"]]
        self.returns = [r.double().numpy().reshape(-1).copy() for r in state["returns"]]
        self.alp = np.array([window_alp(r) for r in self.returns])  # a function of the windows
        self.splits = int(state["splits"])


def make_riac_curriculum(cfg, env, *, device="cpu", keys: GoalKeys = DEFAULT_KEYS, **_) -> BoxTeacherCurriculum:
    """Build RIAC from ``cfg.curriculum`` (``random_ratio``, ``region_*``) in the env's goal box."""
    c = cfg.curriculum

    def make_teacher(dim, rng):
        return RIACTeacher(
            dim,
            rng,
            random_ratio=c.random_ratio,
            max_points=c.region_max_points,
            split_attempts=c.region_split_attempts,
            min_fraction=c.region_min_fraction,
        )

    return BoxTeacherCurriculum.in_goal_box(cfg, env, RIAC_SALT, make_teacher, keys=keys, device=device)

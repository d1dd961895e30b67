"""Gaussian kernel density estimate on standardised points (mrl's ``RawKernelDensity``).

Own torch code rather than sklearn's ``KernelDensity``: it scores the thousands of candidate
goals of a reset in one batched pass on the run's device, and its fitted state is tensors, which
checkpoints load with ``weights_only=True``. ``tests/curriculum/test_mega.py`` checks that it
equals sklearn's ``score_samples``.
"""

from __future__ import annotations

import math

import torch

STD_EPS = 1e-4  # added to the fitted std, as mrl does (a constant coordinate must not divide by 0)
_CHUNK_ELEMENTS = 1 << 22  # query x point distances computed at once (16 MiB in fp32)


def gaussian_kde_log_density(points: torch.Tensor, queries: torch.Tensor, bandwidth: float) -> torch.Tensor:
    """``log (1/N) sum_i N(q; x_i, h^2 I)`` for each query ``[m, d]`` given points ``[N, d]``: ``[m]``.

    The normalisation is sklearn's for ``kernel="gaussian"``, so values equal ``score_samples``.
    """
    n, d = points.shape
    h = float(bandwidth)
    log_norm = -math.log(n) - 0.5 * d * math.log(2 * math.pi) - d * math.log(h)
    chunk = max(1, _CHUNK_ELEMENTS // n)
    out = []
    for q in queries.split(chunk):
        # the direct difference, not the |x|^2 + |y|^2 - 2xy matmul trick: at h = 0.1 its rounding
        # error is multiplied by 1 / (2 h^2) = 50
        log_k = torch.cdist(q, points, compute_mode="donot_use_mm_for_euclid_dist").square_().mul_(-0.5 / h**2)
        top = log_k.amax(1, keepdim=True)
        # logsumexp by hand: terms below e^-80 of the largest add < N e^-80 (relative), and clamping them
        # keeps exp out of the denormal range, where it is ~10x slower on x86 (4.7x for the whole call)
        out.append(log_k.sub_(top).clamp_min_(-80.0).exp_().sum(1).log_() + top.squeeze(1))
    if not out:
        return queries.new_zeros(0)
    return torch.cat(out) + log_norm


class GaussianKDE:
    """A Gaussian KDE fitted on points standardised per coordinate (mrl, bandwidth 0.1).

    :meth:`log_density` is the density in the points' own units (the standardisation's
    Jacobian included), so densities of two KDEs sharing one standardisation compare directly.

    Args:
        bandwidth: kernel std in standardised units.
    """

    def __init__(self, bandwidth: float) -> None:
        self.bandwidth = float(bandwidth)
        self.points: torch.Tensor | None = None  # [N, d] standardised
        self.mean: torch.Tensor | None = None  # [d]
        self.std: torch.Tensor | None = None  # [d]

    @property
    def ready(self) -> bool:
        return self.points is not None

    def fit(self, x: torch.Tensor, mean: torch.Tensor | None = None, std: torch.Tensor | None = None) -> GaussianKDE:
        """Fit on ``x [N, d]``, standardised by its own mean/std (population std + 1e-4) unless given."""
        x = x.float()
        if mean is None or std is None:
            mean, std = x.mean(0), x.std(0, correction=0) + STD_EPS
        self.mean, self.std = mean.to(x), std.to(x)
        self.points = (x - self.mean) / self.std
        return self

    def log_density(self, x: torch.Tensor) -> torch.Tensor:
        """Log density at ``x [..., d]``, shape ``[...]``."""
        if not self.ready:
            raise RuntimeError("fit the KDE before evaluating it")
        flat = x.reshape(-1, x.shape[-1]).to(self.points)
        z = (flat - self.mean) / self.std
        log_p = gaussian_kde_log_density(self.points, z, self.bandwidth) - self.std.log().sum()
        return log_p.reshape(x.shape[:-1])

    def state_dict(self) -> dict:
        if not self.ready:
            return {}
        return {"points": self.points, "mean": self.mean, "std": self.std}

    def load_state_dict(self, state: dict, device: str | torch.device | None = None) -> None:
        if not state:
            self.points = self.mean = self.std = None
            return
        self.points, self.mean, self.std = (state[k].to(device) for k in ("points", "mean", "std"))

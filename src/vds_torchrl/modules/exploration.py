"""Baselines HER exploration: random actions with prob. ``random_eps``, else Gaussian noise."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys


class EpsilonGaussianExploration(TensorDictModuleBase):
    """Perturb ``keys.action`` in a tensordict in place.

    torchrl's ``AdditiveGaussianModule`` covers the Gaussian part only; HER's mixture
    with uniform random actions (``random_eps``) is this one module.
    """

    def __init__(
        self, max_action: float, noise_eps: float = 0.2, random_eps: float = 0.3, keys: GoalKeys = DEFAULT_KEYS
    ) -> None:
        super().__init__()
        self.max_action, self.noise_eps, self.random_eps, self.keys = max_action, noise_eps, random_eps, keys
        self.in_keys = [keys.action]
        self.out_keys = [keys.action]

    def forward(self, tensordict):
        u = tensordict.get(self.keys.action)
        u = (u + self.noise_eps * self.max_action * torch.randn_like(u)).clamp(-self.max_action, self.max_action)
        random_u = (torch.rand_like(u) * 2 - 1) * self.max_action
        pick_random = torch.rand(u.shape[:-1] + (1,), device=u.device) < self.random_eps
        tensordict.set(self.keys.action, torch.where(pick_random, random_u, u))
        return tensordict


class RandomActionPhase(TensorDictModuleBase):
    """While ``active``, replace ``keys.action`` by a uniform action in ``[-max_action, max_action]``.

    Appended to the exploring policy for ``algo.random_steps`` (mrl's ``initial_explore``); the
    trainer switches it per cycle. Inactive, it leaves the action (and every RNG stream) alone.
    """

    def __init__(self, max_action: float, keys: GoalKeys = DEFAULT_KEYS) -> None:
        super().__init__()
        self.max_action, self.keys, self.active = max_action, keys, False
        self.in_keys = [keys.action]
        self.out_keys = [keys.action]

    def forward(self, tensordict):
        if self.active:
            u = tensordict.get(self.keys.action)
            tensordict.set(self.keys.action, (torch.rand_like(u) * 2 - 1) * self.max_action)
        return tensordict

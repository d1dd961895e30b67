"""SAC's stochastic actor: a tanh-Normal policy on the normalised input, and fixed-mode wrappers.

The network is torchrl's SAC example actor (an MLP giving loc and a biased-softplus scale
with lower bound 0.1) with Baselines' layer sizes and Glorot initialisation; the distribution
is torchrl's ``TanhNormal`` on ``[-max_u, max_u]``. Its deterministic action is
``max_u * tanh(loc)`` (``TanhNormal.deterministic_sample``).
"""

from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, TanhNormal

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.networks import baselines_mlp

#: where the actor writes its distribution parameters (read by its TanhNormal)
LOC, SCALE = "loc", "scale"


class GaussianActorNet(nn.Module):
    """``x -> (loc, scale)``: an MLP with ``2 * action_dim`` outputs split by ``NormalParamExtractor``."""

    def __init__(self, in_dim: int, action_dim: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.mlp = baselines_mlp(in_dim, 2 * action_dim, hidden, layers)
        self.extract = NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=0.1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # .float(): under bf16 autocast the distribution, its samples and log-probs stay fp32
        return self.extract(self.mlp(x).float())


def make_tanh_normal_actor(
    obs_dim: int,
    goal_dim: int,
    action_dim: int,
    max_action: float,
    hidden: int = 256,
    layers: int = 3,
    keys: GoalKeys = DEFAULT_KEYS,
) -> ProbabilisticActor:
    """Stochastic policy on ``keys.normalized_input``, writing ``keys.action`` in ``[-max_u, max_u]``."""
    net = TensorDictModule(
        GaussianActorNet(obs_dim + goal_dim, action_dim, hidden, layers),
        in_keys=[keys.normalized_input],
        out_keys=[LOC, SCALE],
    )
    spec = Bounded(-max_action, max_action, shape=(action_dim,))
    return ProbabilisticActor(
        net,
        in_keys=[LOC, SCALE],
        out_keys=[keys.action],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -float(max_action), "high": float(max_action)},
        default_interaction_type=ExplorationType.DETERMINISTIC,
    )


class FixedExploration(TensorDictModuleBase):
    """Run ``module`` under one exploration type, whatever the caller's context.

    ``DETERMINISTIC``: the tanh-Normal's deterministic action (evaluation, curricula's ``pi(s0, g)``);
    ``RANDOM``: a sample (the behaviour policy; torchrl's collector would otherwise pick for us).
    """

    def __init__(self, module: TensorDictModuleBase, exploration_type: ExplorationType) -> None:
        super().__init__()
        self.module, self.exploration_type = module, exploration_type
        self.in_keys, self.out_keys = list(module.in_keys), list(module.out_keys)

    def forward(self, tensordict):
        with set_exploration_type(self.exploration_type):
            return self.module(tensordict)

"""Actor and critic of Baselines HER as TensorDict modules."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MLP

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.normalizer import ObsGoalNormalizer


def xavier_init_(module: nn.Module) -> nn.Module:
    """Glorot-uniform weights and zero biases, the initialisation of Baselines HER's TF layers."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)
    return module


def baselines_mlp(in_dim: int, out_dim: int, hidden: int, layers: int, layer_norm: bool = False) -> MLP:
    """``layers`` hidden ReLU layers of ``hidden`` units, Glorot-initialised (:func:`xavier_init_`).

    ``layer_norm``: LayerNorm after each hidden Linear, before its ReLU (mrl's ``FCBody``).
    """
    norm = {"norm_class": nn.LayerNorm, "norm_kwargs": {"normalized_shape": hidden}} if layer_norm else {}
    return xavier_init_(
        MLP(in_features=in_dim, out_features=out_dim, num_cells=[hidden] * layers, activation_class=nn.ReLU, **norm)
    )


class DeterministicActorNet(nn.Module):
    """``max_u * tanh(MLP(x))``."""

    def __init__(
        self, in_dim: int, action_dim: int, hidden: int, layers: int, max_action: float, layer_norm: bool = False
    ) -> None:
        super().__init__()
        self.mlp = baselines_mlp(in_dim, action_dim, hidden, layers, layer_norm)
        self.max_action = max_action

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # .float(): under bf16 autocast the action (and the action-L2 penalty on it) stays fp32
        return self.max_action * torch.tanh(self.mlp(x).float())


class QNet(nn.Module):
    """``MLP([x, u / max_u])`` -> one Q value."""

    def __init__(
        self, in_dim: int, action_dim: int, hidden: int, layers: int, max_action: float, layer_norm: bool = False
    ) -> None:
        super().__init__()
        self.mlp = baselines_mlp(in_dim + action_dim, 1, hidden, layers, layer_norm)
        self.max_action = max_action

    def forward(self, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # .float(): under bf16 autocast Q values, TD targets and every loss reduction stay fp32
        return self.mlp(torch.cat([x, action / self.max_action], dim=-1)).float()


def make_normalizer_module(
    obs_dim: int, goal_dim: int, eps: float, clip: float, clip_obs: float, keys: GoalKeys = DEFAULT_KEYS
) -> TensorDictModule:
    """Writes ``keys.normalized_input`` from observation and desired goal."""
    return TensorDictModule(
        ObsGoalNormalizer(obs_dim, goal_dim, eps=eps, clip=clip, clip_obs=clip_obs),
        in_keys=[keys.observation, keys.desired_goal],
        out_keys=[keys.normalized_input],
    )


def make_actor(
    obs_dim: int,
    goal_dim: int,
    action_dim: int,
    max_action: float,
    hidden: int = 256,
    layers: int = 3,
    keys: GoalKeys = DEFAULT_KEYS,
    layer_norm: bool = False,
) -> TensorDictModule:
    """Deterministic policy on the normalised input."""
    net = DeterministicActorNet(obs_dim + goal_dim, action_dim, hidden, layers, max_action, layer_norm)
    return TensorDictModule(net, in_keys=[keys.normalized_input], out_keys=[keys.action])


def make_critic(
    obs_dim: int,
    goal_dim: int,
    action_dim: int,
    max_action: float,
    hidden: int = 256,
    layers: int = 3,
    keys: GoalKeys = DEFAULT_KEYS,
    layer_norm: bool = False,
) -> TensorDictModule:
    """Q(s, a, g) on the normalised input and the scaled action."""
    net = QNet(obs_dim + goal_dim, action_dim, hidden, layers, max_action, layer_norm)
    return TensorDictModule(net, in_keys=[keys.normalized_input, keys.action], out_keys=[keys.state_action_value])


def make_policy(normalizer: TensorDictModule, actor: TensorDictModule) -> TensorDictSequential:
    """Deterministic acting policy: normalise, then act (evaluation uses it as is)."""
    return TensorDictSequential(normalizer, actor)

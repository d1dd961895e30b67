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


def orthogonal_init_(module: nn.Module, output_scale: float = 0.1) -> nn.Module:
    """Orthogonal weights and zero biases, the last Linear scaled by ``output_scale`` (mrl's ``layer_init``)."""
    linears = [layer for layer in module.modules() if isinstance(layer, nn.Linear)]
    for layer in linears:
        nn.init.orthogonal_(layer.weight)
        nn.init.zeros_(layer.bias)
    with torch.no_grad():
        linears[-1].weight.mul_(output_scale)
    return module


ACTIVATIONS = {"relu": nn.ReLU, "gelu": nn.GELU}  # algo.activation
INITS = {"xavier": xavier_init_, "orthogonal": orthogonal_init_}  # algo.init


def baselines_mlp(
    in_dim: int,
    out_dim: int,
    hidden: int,
    layers: int,
    layer_norm: bool = False,
    activation: str = "relu",
    init: str = "xavier",
) -> MLP:
    """``layers`` hidden layers of ``hidden`` units; Baselines' by default (ReLU, Glorot-initialised).

    ``layer_norm``: LayerNorm after each hidden Linear, before its activation (mrl's ``FCBody``);
    ``activation``/``init``: a key of :data:`ACTIVATIONS` / :data:`INITS` (mrl: gelu / orthogonal).
    """
    norm = {"norm_class": nn.LayerNorm, "norm_kwargs": {"normalized_shape": hidden}} if layer_norm else {}
    act = ACTIVATIONS[str(activation)]
    return INITS[str(init)](
        MLP(in_features=in_dim, out_features=out_dim, num_cells=[hidden] * layers, activation_class=act, **norm)
    )


class DeterministicActorNet(nn.Module):
    """``max_u * tanh(MLP(x))``."""

    def __init__(self, in_dim: int, action_dim: int, hidden: int, layers: int, max_action: float, **style) -> None:
        super().__init__()
        self.mlp = baselines_mlp(in_dim, action_dim, hidden, layers, **style)
        self.max_action = max_action

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # .float(): under bf16 autocast the action (and the action-L2 penalty on it) stays fp32
        return self.max_action * torch.tanh(self.mlp(x).float())


class QNet(nn.Module):
    """``MLP([x, u / max_u])`` -> one Q value."""

    def __init__(self, in_dim: int, action_dim: int, hidden: int, layers: int, max_action: float, **style) -> None:
        super().__init__()
        self.mlp = baselines_mlp(in_dim + action_dim, 1, hidden, layers, **style)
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
    **style,
) -> TensorDictModule:
    """Deterministic policy on the normalised input (``style``: :func:`baselines_mlp`'s keywords)."""
    net = DeterministicActorNet(obs_dim + goal_dim, action_dim, hidden, layers, max_action, **style)
    return TensorDictModule(net, in_keys=[keys.normalized_input], out_keys=[keys.action])


def make_critic(
    obs_dim: int,
    goal_dim: int,
    action_dim: int,
    max_action: float,
    hidden: int = 256,
    layers: int = 3,
    keys: GoalKeys = DEFAULT_KEYS,
    **style,
) -> TensorDictModule:
    """Q(s, a, g) on the normalised input and the scaled action (``style``: :func:`baselines_mlp`'s keywords)."""
    net = QNet(obs_dim + goal_dim, action_dim, hidden, layers, max_action, **style)
    return TensorDictModule(net, in_keys=[keys.normalized_input, keys.action], out_keys=[keys.state_action_value])


def make_policy(normalizer: TensorDictModule, actor: TensorDictModule) -> TensorDictSequential:
    """Deterministic acting policy: normalise, then act (evaluation uses it as is)."""
    return TensorDictSequential(normalizer, actor)

"""Twin critics of TD3 and SAC: two independent Q networks, and their pessimistic minimum."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.networks import make_critic


def make_twin_critics(*critic_args, n: int = 2, **critic_kwargs) -> list[TensorDictModule]:
    """``n`` Baselines critics (:func:`~vds_torchrl.modules.networks.make_critic` of the arguments),
    each with its own Glorot initialisation (torchrl's losses stack them)."""
    return [make_critic(*critic_args, **critic_kwargs) for _ in range(n)]


class TwinQMin(TensorDictModuleBase):
    """``min_i Q_i(s, a, g)`` over a torchrl loss's stacked *online* critics, written to ``state_action_value``.

    The loss owns the critics' parameters (``qvalue_network_params``, leading dim = critics);
    this module reads them at every call, so it always sees the trained values. Not a
    parameter owner: optimisers and checkpoints go through the loss.
    """

    def __init__(self, loss, keys: GoalKeys = DEFAULT_KEYS) -> None:
        super().__init__()
        self.__dict__["_loss"] = loss  # a reference, not a submodule
        self.keys = keys
        self.in_keys = list(loss.qvalue_network.in_keys)
        self.out_keys = [keys.state_action_value]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loss, key = self._loss, self.keys.state_action_value
        network, params = loss.qvalue_network, loss.qvalue_network_params
        q = []
        for i in range(params.batch_size[0]):
            with params[i].to_module(network, preserve_module_state=False):
                q.append(network(tensordict.select(*self.in_keys, strict=False)).get(key))
        tensordict.set(key, torch.stack(q).amin(0))
        return tensordict

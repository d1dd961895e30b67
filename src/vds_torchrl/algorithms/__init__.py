"""Off-policy algorithms (``algo=`` config group) and their registry.

An entry names the algorithm's config schema and its agent class (as ``"module:Class"``, loaded
when a run is built); the agent exposes ``from_config(cfg.algo, env, gamma, device, keys)``,
``policy`` (deterministic), ``explore_policy``, ``update(batch) -> TensorDict``,
``update_normalizer``, ``target_updater`` and ``state_dict``/``load_state_dict``.
Adding an algorithm = one module here, one yaml under ``conf/algo/``, one line below.
"""

from __future__ import annotations

from dataclasses import dataclass

from vds_torchrl.config import AlgoConfig, SACConfig, TD3Config
from vds_torchrl.registry import Registry, load_object


@dataclass(frozen=True)
class AlgorithmSpec:
    schema: type  # structured config of ``algo.*``
    agent: str  # "module:Class" of the agent

    def agent_class(self) -> type:
        return load_object(self.agent)


ALGORITHMS: Registry[AlgorithmSpec] = Registry("algorithm", "algo.name")
ALGORITHMS.register("ddpg", AlgorithmSpec(schema=AlgoConfig, agent="vds_torchrl.algorithms.ddpg:DDPGAgent"))
ALGORITHMS.register("td3", AlgorithmSpec(schema=TD3Config, agent="vds_torchrl.algorithms.td3:TD3Agent"))
ALGORITHMS.register("sac", AlgorithmSpec(schema=SACConfig, agent="vds_torchrl.algorithms.sac:SACAgent"))

__all__ = ["ALGORITHMS", "AlgorithmSpec"]

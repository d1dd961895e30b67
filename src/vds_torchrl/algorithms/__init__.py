"""Off-policy algorithms (``algo=`` config group) and their registry.

An entry names the algorithm's config schema and its agent class; the agent exposes
``policy`` (deterministic), ``explore_policy``, ``update(batch) -> TensorDict``,
``update_normalizer``, ``target_updater`` and ``state_dict``/``load_state_dict``.
Adding an algorithm = one module here, one yaml under ``conf/algo/``, one line below.
"""

from __future__ import annotations

from dataclasses import dataclass

from vds_torchrl.algorithms.ddpg import DDPGAgent
from vds_torchrl.config import AlgoConfig
from vds_torchrl.registry import Registry


@dataclass(frozen=True)
class AlgorithmSpec:
    schema: type  # structured config of ``algo.*``
    agent: type  # built with ``agent.from_config(cfg.algo, env, gamma, device, keys)``


ALGORITHMS: Registry[AlgorithmSpec] = Registry("algorithm", "algo.name")
ALGORITHMS.register("ddpg", AlgorithmSpec(schema=AlgoConfig, agent=DDPGAgent))

__all__ = ["ALGORITHMS", "AlgorithmSpec", "DDPGAgent"]

"""Builders: each ``make_*`` turns its part of the run config into a component, via the registries."""

from __future__ import annotations

import logging
import random
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.envs import EnvBase

from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.curriculum import CURRICULA, Curriculum
from vds_torchrl.envs.factory import make_env
from vds_torchrl.envs.specs import GoalEnvDims
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.precision import FP32, Autocast, resolve_precision
from vds_torchrl.replay.her import EpisodeMemmapStorage, EpisodeReplayBuffer
from vds_torchrl.validation import validate_config

log = logging.getLogger(__name__)

#: evaluation envs are seeded this far from the training ones, so the two never share goal streams
EVAL_SEED_OFFSET = 1_000_003


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU."""
    name = str(name)  # a Device member prints as its value
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device={name}: CUDA is not available here; use device=cpu or device=auto")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def make_envs(cfg: DictConfig, device: torch.device, keys: GoalKeys = DEFAULT_KEYS) -> tuple[EnvBase, EnvBase]:
    """The training and the evaluation env of ``cfg.env``, seeded from ``cfg.seed``."""
    kw = dict(
        num_envs=cfg.env.num_envs,
        max_episode_steps=cfg.env.max_episode_steps,
        device=device,
        keys=keys,
        workers=cfg.env.workers,
    )
    train_env = make_env(cfg.env.id, seed=cfg.seed, **kw)
    return train_env, make_env(cfg.env.id, seed=cfg.seed + EVAL_SEED_OFFSET, **kw)


def discount(cfg: DictConfig, episode_length: int) -> float:
    """``algo.gamma``, or Baselines' ``1 - 1/T`` when it is null."""
    return cfg.algo.gamma if cfg.algo.gamma is not None else 1.0 - 1.0 / episode_length


def make_agent(
    cfg: DictConfig,
    env: EnvBase,
    gamma: float,
    device: torch.device,
    keys: GoalKeys = DEFAULT_KEYS,
    autocast: Autocast = FP32,
):
    """The ``algo.name`` agent of the algorithm registry."""
    agent_class = ALGORITHMS[cfg.algo.name].agent_class()
    return agent_class.from_config(cfg.algo, env, gamma, device, keys, autocast=autocast, compile=cfg.trainer.compile)


def relabel_probability(her_cfg) -> float:
    """Share of future-relabelled transitions: ``replay_k / (1 + replay_k + actual_k)``, 0 without HER.

    Written ``1 - (1 + actual_k) / (1 + replay_k + actual_k)``: Baselines' ``1 - 1/(1 + replay_k)`` when actual_k = 0.
    """
    f, a = float(her_cfg.replay_k), float(her_cfg.actual_k)
    return 1.0 - (1.0 + a) / (1.0 + f + a) if her_cfg.enabled else 0.0


def actual_probability(her_cfg) -> float:
    """Share relabelled with other episodes' desired goals: ``actual_k / (1 + replay_k + actual_k)`` (mrl)."""
    f, a = float(her_cfg.replay_k), float(her_cfg.actual_k)
    return a / (1.0 + f + a) if her_cfg.enabled else 0.0


def make_replay(
    cfg: DictConfig, env: EnvBase, run_dir: Path, device: torch.device, keys: GoalKeys = DEFAULT_KEYS
) -> EpisodeReplayBuffer:
    """Whole-episode replay with HER; memory-mapped in the run folder above the memory budget."""
    a, t = cfg.algo, env.max_episode_steps
    n_episodes = max(1, a.buffer_size // t)
    dims = GoalEnvDims.from_env(env, keys)
    floats_per_frame = dims.observation + 2 * dims.goal + dims.action
    nbytes = n_episodes * (t + 1) * (4 * floats_per_frame + 1)
    storage = None
    if nbytes > a.replay_memory_budget_gb * 2**30:
        scratch = Path(run_dir) / "replay_memmap"
        log.info(
            "replay buffer (%.1f GB) exceeds the %.1f GB budget: memory-mapped in %s",
            nbytes / 2**30,
            a.replay_memory_budget_gb,
            scratch,
        )
        # scratch space only (checkpoints hold the rows): an earlier session's files would block the new maps,
        # and torchrl's existsok=True would reuse files of another size (tensordict warns, then will refuse)
        shutil.rmtree(scratch, ignore_errors=True)
        storage = EpisodeMemmapStorage(n_episodes, scratch_dir=str(scratch), device=device)
    return EpisodeReplayBuffer(
        a.buffer_size,
        t,
        env.family,
        relabel_probability(a.her),
        batch_size=a.batch_size,
        keys=keys,
        device=device,
        storage=storage,
        actual_probability=actual_probability(a.her),
        future_warm_up=a.her.future_warm_up if a.her.enabled else 0,
    )


def make_exploring_policy(cfg: DictConfig, agent, env: EnvBase, keys: GoalKeys = DEFAULT_KEYS):
    """The agent's exploring policy, followed by mrl's initial random actions when ``algo.random_steps > 0``.

    Returns ``(policy, random_phase)``; ``random_phase`` is None without random steps (the trainer switches it).
    """
    if cfg.algo.random_steps <= 0:
        return agent.explore_policy, None
    from tensordict.nn import TensorDictSequential

    from vds_torchrl.modules.exploration import RandomActionPhase

    random_phase = RandomActionPhase(GoalEnvDims.from_env(env, keys).max_action, keys)
    return TensorDictSequential(agent.explore_policy, random_phase), random_phase


def make_curriculum(cfg: DictConfig, **components) -> Curriculum:
    """The ``curriculum.method`` entry of the curriculum registry, labelled ``curriculum.name``.

    ``components`` are what a curriculum may use: ``env``, ``agent``, ``replay``, ``gamma``,
    ``device``, ``keys``, ``autocast`` (the run's precision).
    """
    curriculum = CURRICULA[cfg.curriculum.method].builder()(cfg, **components)
    curriculum.name = cfg.curriculum.name
    return curriculum


@dataclass
class Components:
    """Everything a run is made of, built from one config."""

    train_env: EnvBase  # the base training env (the curriculum wraps it for collection)
    eval_env: EnvBase
    agent: object
    replay: EpisodeReplayBuffer
    curriculum: Curriculum
    gamma: float
    device: torch.device
    autocast: Autocast  # the run's resolved precision (trainer.precision=auto differs between machines)


def build_components(cfg: DictConfig, run_dir: Path, keys: GoalKeys = DEFAULT_KEYS) -> Components:
    """Seed, then build envs, agent, replay and curriculum in a fixed order (the RNG streams depend on it)."""
    validate_config(cfg)
    device = resolve_device(cfg.device)
    if cfg.trainer.num_threads:
        torch.set_num_threads(cfg.trainer.num_threads)
    seed_everything(cfg.seed)
    train_env, eval_env = make_envs(cfg, device, keys)
    gamma = discount(cfg, train_env.max_episode_steps)
    autocast = resolve_precision(cfg.trainer.precision, device)
    agent = make_agent(cfg, train_env, gamma, device, keys, autocast)
    replay = make_replay(cfg, train_env, run_dir, device, keys)
    curriculum = make_curriculum(
        cfg, env=train_env, agent=agent, replay=replay, gamma=gamma, device=device, keys=keys, autocast=autocast
    )
    return Components(train_env, eval_env, agent, replay, curriculum, gamma, device, autocast)

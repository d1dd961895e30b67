"""Structured configs: the schema every yaml under ``conf/`` extends.

Registered in Hydra's ConfigStore as ``<group>_schema``; a yaml file of a group starts
with ``defaults: [<group>_schema, _self_]``, so a typo or a wrong type in an override
fails at start with Hydra's own message.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING


@dataclass
class EnvConfig:
    name: str = MISSING  # short name of the task (used in run names and plots)
    id: str = MISSING  # gymnasium id (or vds_torchrl/Maze?-v0)
    num_envs: int = 2  # parallel copies; also the rollout batch size per cycle
    workers: bool = False  # step each gymnasium-robotics copy in its own process (torchrl ParallelEnv)
    max_episode_steps: int | None = None  # T; None: the env's own time limit
    n_cycles: int = 50  # cycles per epoch for this task (Baselines: 10 for FetchReach)
    n_epochs: int = 50  # default training length for this task


@dataclass
class HERConfig:
    enabled: bool = True  # false: plain DDPG (no relabelling)
    replay_k: float = 4.0  # relabel probability = 1 - 1 / (1 + replay_k)
    relabel_probability: float | None = None  # overrides replay_k when set


@dataclass
class NormalizerConfig:
    eps: float = 0.01  # lower bound of the std
    clip: float = 5.0  # clip of the normalised value
    clip_obs: float = 200.0  # clip of raw observations and goals


@dataclass
class ExplorationConfig:
    random_eps: float = 0.3  # probability of a uniformly random action
    noise_eps: float = 0.2  # gaussian noise std as a fraction of max_u


@dataclass
class AlgoConfig:
    name: str = "ddpg"  # algorithm name (only DDPG for now)
    hidden: int = 256  # units per hidden layer (actor and critic)
    layers: int = 3  # hidden layers
    lr_actor: float = 1e-3  # Adam learning rate of the actor
    lr_critic: float = 1e-3  # Adam learning rate of the critic
    polyak: float = 0.95  # target = polyak * target + (1 - polyak) * online, once per cycle
    gamma: float | None = None  # discount; None: 1 - 1/T
    action_l2: float = 1.0  # weight of mean((pi/max_u)^2) in the actor loss
    clip_return: bool = True  # clip TD targets to [-1/(1-gamma), 0]
    buffer_size: int = 1_000_000  # replay capacity in transitions
    replay_memory_budget_gb: float = 8.0  # above this the buffer is memory-mapped in the run folder
    batch_size: int = 256  # minibatch size of a DDPG update
    n_batches: int = 40  # DDPG updates per cycle
    her: HERConfig = field(default_factory=HERConfig)
    normalizer: NormalizerConfig = field(default_factory=NormalizerConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)


@dataclass
class CurriculumConfig:
    name: str = MISSING  # uniform | vds
    ensemble_size: int = 3  # K value functions (vds)
    n_candidates: int = 1000  # N candidate goals per proposal (vds)
    disagreement: str = "identity"  # f: identity | var | exp | tanh | square | uniform (vds)
    ensemble_batch_size: int = 1000  # minibatch per member per update (vds)
    ensemble_n_batches: int = 100  # ensemble updates per cycle (vds)
    ensemble_lr: float = 1e-3  # Adam learning rate of each member (vds)


@dataclass
class LoggerConfig:
    backend: str = MISSING  # wandb | csv | none (metrics.jsonl is always written)
    project: str = "vds_torchrl"  # wandb project
    entity: str | None = None  # wandb entity (team or user)
    mode: str = "offline"  # wandb mode: offline | online | disabled
    group: str | None = None  # wandb group; None: <env>-<curriculum>
    tags: list = field(default_factory=list)  # wandb tags


@dataclass
class TrainerConfig:
    n_epochs: int | None = None  # epochs; None: env.n_epochs
    n_cycles: int | None = None  # cycles per epoch; None: env.n_cycles
    n_test_rollouts: int = 10  # evaluation rollouts per parallel env per epoch
    progress_bar: bool = True  # tqdm bar with steps/s and success
    checkpoint_every: int = 1  # epochs between checkpoints (0: only at the end)
    num_threads: int | None = None  # torch intra-op threads; None: torch's default


@dataclass
class VizConfig:
    every: int = 0  # epochs between goal-space figures (PNG in <run>/figures, and wandb); 0: off
    grid: int = 41  # grid points per axis of the goal-space heat-maps


@dataclass
class Config:
    env: EnvConfig = MISSING
    algo: AlgoConfig = MISSING
    curriculum: CurriculumConfig = MISSING
    logger: LoggerConfig = MISSING
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    viz: VizConfig = field(default_factory=VizConfig)
    seed: int = 0  # seeds torch, numpy, python and the envs
    device: str = "auto"  # auto | cpu | cuda
    resume: str | None = None  # run folder or checkpoint to continue; "auto": this run folder's checkpoint if any


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    cs.store(group="env", name="env_schema", node=EnvConfig)
    cs.store(group="algo", name="algo_schema", node=AlgoConfig)
    cs.store(group="curriculum", name="curriculum_schema", node=CurriculumConfig)
    cs.store(group="logger", name="logger_schema", node=LoggerConfig)

"""Structured configs: the schema every yaml under ``conf/`` extends.

Stored in Hydra's ConfigStore under ``schema/<group>/<name>``, from the component registries
(:func:`register_configs`); a yaml file of a group starts with
``defaults: [/schema/<group>/<name>@_here_, _self_]``, so a typo or a wrong type in an override
fails at start with Hydra's own message. Choice fields are Enums (:class:`Device`,
:class:`Disagreement`); ranges and cross-field rules, which types cannot express, are checked
once at start by :func:`vds_torchrl.validation.validate_config`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import II, MISSING


class Choice(str, Enum):
    """A config choice: a ``str`` (compares and hashes as its value) that prints as its value.

    OmegaConf returns the member for an Enum-typed field; ``str()``/f-strings/interpolations such
    as ``${curriculum.disagreement}`` give the plain value (``identity``, not ``Disagreement.identity``).
    """

    def __str__(self) -> str:
        return str(self.value)

    __format__ = str.__format__


class Device(Choice):
    """Where the networks and the replay buffer live."""

    auto = "auto"  # CUDA when present, else CPU
    cpu = "cpu"  # always the CPU
    cuda = "cuda"  # the current CUDA device (an error where there is none)


class Precision(Choice):
    """Dtype of the networks' matrix products (``trainer.precision``)."""

    fp32 = "fp32"  # everything in float32
    bf16 = "bf16"  # bf16 autocast for network forward/backward; weights, optimizer, normaliser, losses fp32
    auto = "auto"  # bf16 on CUDA GPUs from Ampere (8.0) on and on CPUs with AMX or AVX512-BF16, else fp32


class Activation(Choice):
    """Hidden-layer nonlinearity of the actor and critic (``algo.activation``)."""

    relu = "relu"  # Baselines
    gelu = "gelu"  # mrl's FCBody default (what its FetchPush benchmark nets use)


class NetInit(Choice):
    """Weight initialisation of the actor and critic (``algo.init``)."""

    xavier = "xavier"  # Glorot-uniform weights, zero biases (Baselines' TF layers)
    orthogonal = "orthogonal"  # orthogonal weights, zero biases, output layer x 0.1 (mrl's layer_init)


class NormalizerSource(Choice):
    """Which data updates the agent's observation/goal normaliser (``algo.normalizer.source``)."""

    her_samples = "her_samples"  # HER-relabelled samples of each cycle's new episodes (Baselines)
    visited = "visited"  # every visited (observation, desired goal) of the new episodes (mrl)


class BatchDraw(Choice):
    """How the loop draws a cycle's ``algo.n_batches`` replay batches (``algo.batch_draw``)."""

    per_cycle = "per_cycle"  # all at once (one draw, gather and relabelling; faster, same distribution)
    per_update = "per_update"  # one draw per update: the random-number order of versions before 2026-12-25


class Disagreement(Choice):
    """f: ensemble std -> sampling weight of a candidate goal (keys of curriculum.vds.DISAGREEMENT_FUNCTIONS)."""

    identity = "identity"  # f(s) = s (the paper's default)
    var = "var"  # f(s) = s^2, the ensemble variance
    exp = "exp"  # f(s) = exp(s)
    tanh = "tanh"  # f(s) = tanh(s) (paper Appendix E)
    square = "square"  # f(s) = s^2 (same number as var)
    uniform = "uniform"  # f(s) = 1: uniform over the candidates (ablation)


@dataclass
class EnvConfig:
    name: str = MISSING  # short name of the task (used in run names and plots)
    id: str = MISSING  # gymnasium id (or vds_torchrl/Maze?-v0)
    num_envs: int = 2  # parallel copies; also the rollout batch size per cycle
    workers: bool = False  # step each gymnasium-robotics copy in its own process (torchrl ParallelEnv)
    max_episode_steps: int = MISSING  # T, episode length (registry default per task)
    n_cycles: int = MISSING  # cycles per epoch for this task (Baselines: 10 for FetchReach)
    n_epochs: int = MISSING  # default training length for this task


@dataclass
class HERConfig:
    enabled: bool = True  # false: plain DDPG (no relabelling)
    replay_k: float = 4.0  # future relabelling: share replay_k / (1 + replay_k + actual_k) of a batch (0.8 for 4)
    actual_k: float = 0.0  # other episodes' desired goals (mrl "actual"): share actual_k / (1 + replay_k + actual_k)
    future_warm_up: int = 0  # every replayed goal a future one while the buffer holds <= this many transitions (mrl)


@dataclass
class NormalizerConfig:
    eps: float = 0.01  # lower bound of the std
    clip: float = 5.0  # clip of the normalised value
    clip_obs: float = 200.0  # clip of raw observations and goals
    source: NormalizerSource = NormalizerSource.her_samples  # her_samples (Baselines) | visited (mrl)


@dataclass
class ExplorationConfig:
    random_eps: float = 0.3  # probability of a uniformly random action
    noise_eps: float = 0.2  # gaussian noise std as a fraction of max_u


@dataclass
class AlgoConfig:
    name: str = "ddpg"  # algorithm: a key of the algorithm registry (vds_torchrl.algorithms.ALGORITHMS)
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
    batch_draw: BatchDraw = BatchDraw.per_cycle  # per_cycle | per_update (reproduces runs of older versions exactly)
    layer_norm: bool = False  # LayerNorm after each hidden linear, before its activation (actor, critic; ddpg only)
    activation: Activation = Activation.relu  # hidden nonlinearity: relu (Baselines) | gelu (mrl); ddpg only
    init: NetInit = NetInit.xavier  # xavier (Baselines) | orthogonal (mrl: output layer x 0.1); ddpg only
    target_update_every: int = 0  # 0: one target update per cycle; N > 0: one after every N agent updates (ddpg only)
    warmup_steps: int = 0  # no agent updates (nor target updates) until this many env steps were collected
    random_steps: int = 0  # uniformly random actions in the cycles that start before this many env steps
    her: HERConfig = field(default_factory=HERConfig)  # hindsight relabelling of replayed goals
    normalizer: NormalizerConfig = field(default_factory=NormalizerConfig)  # running mean/std of obs and goals
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)  # behaviour-policy noise


@dataclass
class TD3Config(AlgoConfig):
    """``algo=td3_her | td3``: Fujimoto et al.'s TD3 on the DDPG schema (SPEC section 8)."""

    name: str = "td3"  # algorithm registry entry
    policy_noise: float = 0.2  # target policy smoothing: noise std on pi'(s') as a fraction of max_u
    noise_clip: float = 0.5  # clip of that noise as a fraction of max_u
    policy_delay: int = 2  # one actor step every policy_delay critic steps (updates)


@dataclass
class SACConfig(AlgoConfig):
    """``algo=sac_her | sac``: torchrl's SAC (twin Q, learned temperature) on the DDPG schema (SPEC section 8)."""

    name: str = "sac"  # algorithm registry entry
    alpha_init: float = 0.1  # initial entropy temperature alpha (torchrl: 1.0; see conf/algo/sac_her.yaml)
    fixed_alpha: bool = False  # true: keep alpha = alpha_init; false: learn it towards target_entropy
    target_entropy: float | None = None  # entropy the temperature tunes towards; None: torchrl's auto, -action_dim
    lr_alpha: float = 1e-3  # Adam learning rate of log(alpha)


@dataclass
class CurriculumConfig:
    name: str = MISSING  # label in run names, wandb groups and plots (the preset's name, e.g. vds_light)
    method: str = MISSING  # curriculum: a key of the curriculum registry (vds_torchrl.curriculum.CURRICULA)
    ensemble_size: int = 3  # K value functions (vds)
    n_candidates: int = 1000  # N candidate goals per proposal (vds)
    disagreement: Disagreement = Disagreement.identity  # f: identity | var | exp | tanh | square | uniform (vds)
    ensemble_batch_size: int = 1000  # minibatch per member per update (vds)
    ensemble_n_batches: int = 100  # ensemble updates per cycle (vds)
    ensemble_lr: float = 1e-3  # Adam learning rate of each member (vds)
    # the box teachers (SPEC section 7): goals in the env's goal box, normalised to [0, 1]^d
    random_ratio: float = 0.2  # share of uniform goals from the box (alp_gmm, covar_gmm, riac)
    bootstrap_episodes: int = 250  # first episodes with uniform goals (alp_gmm, covar_gmm)
    fit_every: int = 250  # episodes between GMM fits (alp_gmm, covar_gmm)
    fit_window: int = 250  # most recent episodes a GMM fit uses (alp_gmm, covar_gmm)
    gmm_min_components: int = 2  # fewest Gaussians tried, best by AIC (alp_gmm, covar_gmm)
    gmm_max_components: int = 10  # most Gaussians tried (alp_gmm, covar_gmm)
    absolute_lp: bool = False  # rank Gaussians by |cov(time, return)| instead of cov (covar_gmm)
    region_max_points: int = 200  # (goal, return) pairs that make a region split (riac)
    region_split_attempts: int = 50  # random splits tried, the best kept (riac)
    region_min_fraction: float = 0.1667  # smallest child side / initial side per dim (riac)
    goid_low: float = 0.1  # intermediate difficulty: mean success >= goid_low (goal_gan)
    goid_high: float = 0.9  # ... and <= goid_high (goal_gan)
    gan_rollouts_per_goal: int = 2  # episodes per generated goal before it is labelled (goal_gan)
    gan_p_old: float = 0.2  # share of goals replayed from earlier intermediate ones (goal_gan)
    gan_goal_noise: float = 0.05  # Gaussian noise std on generated goals, box units (goal_gan)
    gan_update_size: int = 100  # labelled goals between GAN trainings (goal_gan)
    gan_iterations: int = 200  # generator and discriminator steps per GAN training (goal_gan)
    gan_noise_dim: int = 4  # generator input noise size (goal_gan)
    gan_hidden: int = 256  # hidden units of both GAN networks (goal_gan)
    gan_lr: float = 1e-3  # Adam learning rate of both GAN networks (goal_gan)
    # MEGA and OMEGA (mrl): least-density achieved goals from the replay buffer
    kde_bandwidth: float = 0.1  # Gaussian KDE bandwidth on standardised achieved goals (mega, omega)
    kde_refit_every: int = 10  # cycles between KDE refits (mega, omega)
    kde_samples: int = 10000  # achieved goals a KDE fit uses at most (mega, omega)
    cutoff_init: float = -3.0  # initial Q cutoff of candidate goals, also its cap (mrl; mega, omega)
    cutoff_step: float = 1.0  # cutoff change when chosen goals' success leaves the band (mega, omega)
    cutoff_success_low: float = 0.3  # at or below: raise the cutoff, easier goals (mrl; mega, omega)
    cutoff_success_high: float = 0.7  # at or above: lower the cutoff, harder goals (mrl; mega, omega)
    omega_bias: float = -3.0  # b in alpha = 1 / max(b + KL(p_dg || p_ag), 1) (omega)
    omega_dg_samples: int = 1000  # desired goals kept for the KL estimate (omega)


class LoggerBackend(Choice):
    """A metrics sink besides ``metrics.jsonl`` (always written): one torchrl logger each."""

    csv = "csv"  # torchrl CSVLogger: <run>/csv/scalars/<key>.csv
    wandb = "wandb"  # torchrl WandbLogger: <run>/wandb/


class WandbMode(Choice):
    offline = "offline"  # local files only; `wandb sync` uploads them later
    online = "online"  # live sync (falls back to offline when wandb cannot reach its server)
    disabled = "disabled"  # wandb calls do nothing


@dataclass
class LoggerConfig:
    backends: list[LoggerBackend] = MISSING  # any of csv, wandb ([]: metrics.jsonl only), e.g. [csv,wandb]
    project: str = "vds_torchrl"  # wandb project
    entity: str | None = None  # wandb entity (team or user)
    mode: WandbMode = WandbMode.offline  # wandb mode: offline | online | disabled
    group: str | None = None  # wandb group; None: <env>-<curriculum>
    tags: list = field(default_factory=list)  # wandb tags


@dataclass
class TrainerConfig:
    n_epochs: int = II("env.n_epochs")  # epochs of the run (the task's default)
    n_cycles: int = II("env.n_cycles")  # cycles per epoch (the task's default)
    n_test_rollouts: int = 10  # evaluation rollouts per parallel env per epoch
    progress_bar: bool = True  # tqdm bar with steps/s and success
    checkpoint_every: int = 1  # epochs between checkpoints (0: only at the end)
    precision: Precision = Precision.fp32  # fp32 | bf16 | auto (mixed precision of the networks)
    compile: bool = False  # torch.compile the loss forwards (agent and VDS ensemble); eager if compiling fails
    num_threads: int | None = None  # torch intra-op threads; None: torch's default
    overlap: bool = False  # step the next cycle's episodes in a collector process during the updates (policy lag 1)


@dataclass
class VizConfig:
    every: int = 0  # epochs between goal-space figures (PNG in <run>/figures, and wandb); 0: off
    grid: int = 41  # grid points per axis of the goal-space heat-maps


@dataclass
class Config:
    env: EnvConfig = MISSING  # env=<task> (conf/env/)
    algo: AlgoConfig = MISSING  # algo=ddpg_her | ddpg | td3_her | td3 | sac_her | sac (conf/algo/)
    curriculum: CurriculumConfig = MISSING  # curriculum=uniform | vds | vds_light | alp_gmm | ... (conf/curriculum/)
    logger: LoggerConfig = MISSING  # logger=csv | wandb | none (conf/logger/)
    trainer: TrainerConfig = MISSING  # the epoch/cycle schedule (conf/trainer/)
    viz: VizConfig = MISSING  # goal-space figures during training (conf/viz/)
    seed: int = 0  # seeds torch, numpy, python and the envs (>= 0)
    device: Device = Device.auto  # auto (CUDA when present) | cpu | cuda
    resume: str | None = None  # run folder or checkpoint to continue; "auto": this run folder's checkpoint if any


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent), from the component registries.

    Each env entry becomes ``schema/env/<name>`` (id, T and schedule filled in), each algorithm
    ``schema/algo/<name>`` and each curriculum ``schema/curriculum/<name>``; the yaml files of
    ``conf/`` start from them (``defaults: [/schema/<group>/<name>@_here_, _self_]``).
    """
    # imported here, not at the top: the component modules import these schemas
    from vds_torchrl.algorithms import ALGORITHMS
    from vds_torchrl.curriculum import CURRICULA
    from vds_torchrl.envs.registry import ENVS

    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for name, spec in ENVS.items():
        node = EnvConfig(
            name=name,
            id=spec.id,
            max_episode_steps=spec.max_episode_steps,
            n_cycles=spec.n_cycles,
            n_epochs=spec.n_epochs,
        )
        cs.store(group="schema/env", name=name, node=node)
    for name, spec in ALGORITHMS.items():
        cs.store(group="schema/algo", name=name, node=spec.schema(name=name))
    for name, spec in CURRICULA.items():
        cs.store(group="schema/curriculum", name=name, node=spec.schema(name=name, method=name))
    # the groups' typed bases; under schema/ so that Hydra's list of a group's choices shows only conf/'s yaml files
    cs.store(group="schema/logger", name="base", node=LoggerConfig)
    cs.store(group="schema/trainer", name="base", node=TrainerConfig)
    cs.store(group="schema/viz", name="base", node=VizConfig)


def config_dir() -> str:
    """``conf/`` shipped inside the wheel, or the repository's ``conf/`` for an editable install."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "conf", here.parents[1] / "conf"):
        if (candidate / "config.yaml").is_file():
            return str(candidate)
    raise FileNotFoundError(f"vds_torchrl's conf/ not found next to {here}; reinstall the package")


def compose_config(overrides: list[str] | None = None):
    """Compose ``conf/config.yaml`` with ``overrides`` exactly as ``vds-train`` does, without running it.

    The one compose helper of the tests, the benchmarks and notebooks.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides or []))

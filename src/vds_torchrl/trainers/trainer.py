"""The Baselines HER training loop: epochs of cycles of (collect, store, update, target update)."""

from __future__ import annotations

import logging
import random
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.envs import EnvBase
from torchrl.objectives import SoftUpdate

from vds_torchrl.curriculum import Curriculum
from vds_torchrl.envs.factory import SUPPORTED_IDS, make_env
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.modules.networks import make_actor, make_critic, make_normalizer_module, make_policy
from vds_torchrl.objectives.ddpg import HERDDPGLoss
from vds_torchrl.replay.her import EpisodeReplayBuffer, rollout_to_episodes
from vds_torchrl.trainers.metrics import MetricsWriter

log = logging.getLogger(__name__)


class ConfigError(ValueError):
    """A configuration that cannot run; the message names the fix."""


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but CUDA is not available; use device=cpu or device=auto")
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise ConfigError(f"unknown device {name!r}; use auto, cpu or cuda")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def relabel_probability(her_cfg) -> float:
    if not her_cfg.enabled:
        return 0.0
    if her_cfg.relabel_probability is not None:
        p = float(her_cfg.relabel_probability)
    else:
        p = 1.0 - 1.0 / (1.0 + float(her_cfg.replay_k))
    if not 0.0 <= p <= 1.0:
        raise ConfigError(f"HER relabel probability {p} is outside [0, 1]; fix algo.her.replay_k or algo.her.relabel_probability")
    return p


@dataclass
class Agent:
    """The DDPG agent: shared normaliser, actor, critic, loss (with targets) and optimisers."""

    normalizer: TensorDictSequential
    actor: TensorDictSequential
    critic: TensorDictSequential
    policy: TensorDictSequential  # deterministic: normalise -> act
    explore_policy: TensorDictSequential  # policy + HER exploration noise
    loss: HERDDPGLoss
    actor_optim: torch.optim.Optimizer
    critic_optim: torch.optim.Optimizer
    target_updater: SoftUpdate

    def update(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One DDPG step on a replay batch (critic then actor, like Baselines)."""
        self.normalizer(batch)
        self.normalizer(batch.get("next"))
        losses = self.loss(batch)
        self.critic_optim.zero_grad(set_to_none=True)
        self.actor_optim.zero_grad(set_to_none=True)
        # the two losses touch disjoint parameter sets (critic params are detached in the actor loss)
        (losses["loss_value"] + losses["loss_actor"]).backward()
        self.critic_optim.step()
        self.actor_optim.step()
        return {"loss_critic": losses["loss_value"].detach(), "loss_actor": losses["loss_actor"].detach(),
                "q_mean": losses["pred_value"].mean().detach()}


def build_agent(env: EnvBase, cfg: DictConfig, gamma: float, device: torch.device, keys: GoalKeys = DEFAULT_KEYS) -> Agent:
    a = cfg.algo
    obs_dim, goal_dim, act_dim, max_u = env.observation_dim, env.goal_dim, env.action_dim, env.max_action
    normalizer = make_normalizer_module(obs_dim, goal_dim, a.normalizer.eps, a.normalizer.clip, a.normalizer.clip_obs, keys).to(device)
    actor = make_actor(obs_dim, goal_dim, act_dim, max_u, a.hidden, a.layers, keys).to(device)
    critic = make_critic(obs_dim, goal_dim, act_dim, max_u, a.hidden, a.layers, keys).to(device)
    policy = make_policy(normalizer, actor)
    exploration = EpsilonGaussianExploration(max_u, a.exploration.noise_eps, a.exploration.random_eps, keys)
    explore_policy = TensorDictSequential(policy, exploration)
    loss = HERDDPGLoss(actor, critic, gamma=gamma, max_action=max_u, action_l2=a.action_l2, clip_return=a.clip_return, keys=keys)
    actor_optim = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=a.lr_actor)
    critic_optim = torch.optim.Adam(loss.value_network_params.values(True, True), lr=a.lr_critic)
    updater = SoftUpdate(loss, eps=a.polyak)
    return Agent(normalizer, actor, critic, policy, explore_policy, loss, actor_optim, critic_optim, updater)


def make_curriculum(cfg: DictConfig, **components) -> Curriculum:
    """Build the ``curriculum=`` choice; it receives the agent's policy and the replay buffer."""
    name = cfg.curriculum.name
    if name == "uniform":
        from vds_torchrl.curriculum import UniformCurriculum

        return UniformCurriculum()
    if name == "vds":
        from vds_torchrl.curriculum.vds import make_vds_curriculum

        return make_vds_curriculum(cfg, **components)
    raise ConfigError(f"unknown curriculum {name!r}; choose curriculum=uniform or curriculum=vds")


class Trainer:
    """Epoch/cycle/batch schedule of Baselines HER (SPEC section 2).

    Per cycle: one episode per training env with the curriculum's goals and exploration
    noise, stored whole; normaliser update on HER-relabelled samples of those episodes;
    ``n_batches`` DDPG updates; curriculum learning; one polyak target update. Per epoch:
    ``n_test_rollouts`` deterministic rollouts per eval env on the env's own goals.
    """

    def __init__(self, cfg: DictConfig, run_dir: str | Path, keys: GoalKeys = DEFAULT_KEYS) -> None:
        self.cfg, self.keys, self.run_dir = cfg, keys, Path(run_dir)
        self.device = resolve_device(cfg.device)
        if cfg.trainer.num_threads:
            torch.set_num_threads(cfg.trainer.num_threads)
        if cfg.env.id not in SUPPORTED_IDS:
            raise ConfigError(f"unknown env id {cfg.env.id!r}; choose one of {', '.join(SUPPORTED_IDS)}")
        if cfg.algo.batch_size > cfg.algo.buffer_size:
            raise ConfigError(
                f"algo.batch_size={cfg.algo.batch_size} exceeds algo.buffer_size={cfg.algo.buffer_size}; lower the batch or raise the buffer"
            )
        seed_everything(cfg.seed)
        env_kw = dict(num_envs=cfg.env.num_envs, max_episode_steps=cfg.env.max_episode_steps, device=self.device, keys=keys)
        base_env = make_env(cfg.env.id, seed=cfg.seed, **env_kw)
        # evaluation seeds far from the training ones so the two never share goal streams
        self.eval_env = make_env(cfg.env.id, seed=cfg.seed + 1_000_003, **env_kw)
        self.T = base_env.max_episode_steps
        self.gamma = cfg.algo.gamma if cfg.algo.gamma is not None else 1.0 - 1.0 / self.T
        self.n_epochs = cfg.trainer.n_epochs or cfg.env.n_epochs
        self.n_cycles = cfg.trainer.n_cycles or cfg.env.n_cycles
        self.agent = build_agent(base_env, cfg, self.gamma, self.device, keys)
        self.replay = EpisodeReplayBuffer(
            cfg.algo.buffer_size, self.T, base_env.family, relabel_probability(cfg.algo.her),
            batch_size=cfg.algo.batch_size, keys=keys, device=self.device,
        )
        self.curriculum = make_curriculum(
            cfg, env=base_env, agent=self.agent, replay=self.replay, gamma=self.gamma, device=self.device, keys=keys
        )
        self.train_env = self.curriculum.wrap_env(base_env)
        self.epoch, self.env_steps = 0, 0
        self.writer: MetricsWriter | None = None

    # ------------------------------------------------------------------ collection
    @torch.no_grad()
    def collect(self) -> TensorDictBase:
        """One episode per training env with exploration; returns the ``[B, T]`` rollout."""
        rollout = self.train_env.rollout(self.T, self.agent.explore_policy, break_when_any_done=False)
        self.env_steps += rollout.numel()
        return rollout

    @torch.no_grad()
    def evaluate(self) -> float:
        """Last-step success of deterministic rollouts on the env's own uniform goals."""
        successes = []
        for _ in range(self.cfg.trainer.n_test_rollouts):
            r = self.eval_env.rollout(self.T, self.agent.policy, break_when_any_done=False)
            successes.append(r.get(("next", self.keys.is_success))[:, -1].float())
        return torch.cat(successes).mean().item()

    def store(self, rollout: TensorDictBase) -> None:
        """Store whole episodes, then update the normaliser as Baselines does (on HER samples of them)."""
        rows = self.replay.extend(rollout_to_episodes(rollout, self.keys))
        sample = self.replay.sample_from(torch.as_tensor(rows, device=self.device).view(-1), rollout.numel())
        self.agent.normalizer.module.update(sample.get(self.keys.observation), sample.get(self.keys.desired_goal))

    # ------------------------------------------------------------------ loop
    def train_epoch(self, progress=None) -> dict[str, float]:
        cfg = self.cfg
        t_epoch = time.perf_counter()
        t_collect = t_update = t_curr = 0.0
        train_success, stats = [], []
        for _ in range(self.n_cycles):
            t0 = time.perf_counter()
            rollout = self.collect()
            train_success.append(rollout.get(("next", self.keys.is_success))[:, -1].float().mean().item())
            self.store(rollout)
            t1 = time.perf_counter()
            for _ in range(cfg.algo.n_batches):
                stats.append(self.agent.update(self.replay.sample()))
            t2 = time.perf_counter()
            curr_stats = self.curriculum.train_cycle(self.replay)
            self.agent.target_updater.step()
            t3 = time.perf_counter()
            t_collect, t_update, t_curr = t_collect + t1 - t0, t_update + t2 - t1, t_curr + t3 - t2
            if progress is not None:
                progress.update(1)
                progress.set_postfix(steps_per_s=f"{self.env_steps / max(1e-9, time.perf_counter() - self._t_start):.0f}",
                                     train_success=f"{np.mean(train_success):.2f}")
        t_eval = time.perf_counter()
        eval_success = self.evaluate()
        t_end = time.perf_counter()
        self.epoch += 1
        metrics: dict[str, float] = {"epoch": self.epoch, "env_steps": self.env_steps,
                                     "eval/success_rate": eval_success, "train/success_rate": float(np.mean(train_success))}
        if stats:
            for key in stats[0]:
                metrics[f"train/{key}"] = torch.stack([s[key] for s in stats]).mean().item()
        metrics.update({f"curriculum/{k}": v for k, v in self.curriculum.epoch_metrics().items()})
        for k, v in curr_stats.items():
            metrics.setdefault(f"curriculum/{k}", v)
        metrics.update({
            "time/epoch_s": t_end - t_epoch, "time/collect_s": t_collect, "time/update_s": t_update,
            "time/curriculum_s": t_curr, "time/eval_s": t_end - t_eval,
            "time/env_steps_per_s": self.n_cycles * self.T * self.cfg.env.num_envs / (t_end - t_epoch),
        })
        return metrics

    def make_writer(self) -> MetricsWriter:
        cfg = self.cfg
        wandb_kwargs = None
        if cfg.logger.backend == "wandb":
            group = cfg.logger.group or f"{cfg.env.name}-{cfg.curriculum.name}"
            wandb_kwargs = dict(
                name=f"{cfg.env.name}-{cfg.curriculum.name}-seed{cfg.seed}", project=cfg.logger.project,
                entity=cfg.logger.entity, mode=cfg.logger.mode, group=group, tags=list(cfg.logger.tags),
                job_type="train", config=OmegaConf.to_container(cfg, resolve=True),
            )
        return MetricsWriter(self.run_dir, cfg.logger.backend, wandb_kwargs)

    def train(self) -> list[dict[str, float]]:
        """Run all epochs; returns the per-epoch metrics (also written to the run folder)."""
        self.writer = self.writer or self.make_writer()
        history = []
        progress = None
        if self.cfg.trainer.progress_bar:
            from tqdm.auto import tqdm

            progress = tqdm(total=self.n_epochs * self.n_cycles, desc=f"{self.cfg.env.name}/{self.curriculum.name}", unit="cycle")
        self._t_start = time.perf_counter()
        try:
            while self.epoch < self.n_epochs:
                metrics = self.train_epoch(progress)
                self.writer.log(metrics)
                history.append(metrics)
                msg = (f"epoch {metrics['epoch']} | env_steps {metrics['env_steps']} | eval/success_rate "
                       f"{metrics['eval/success_rate']:.3f} | {metrics['time/env_steps_per_s']:.0f} steps/s")
                (progress.write if progress is not None else print)(msg)
                every = self.cfg.trainer.checkpoint_every
                if every and self.epoch % every == 0:
                    self.save_checkpoint()
            self.save_checkpoint()
        finally:
            if progress is not None:
                progress.close()
            self.writer.close()
        return history

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        a = self.agent
        return {
            "loss": a.loss.state_dict(),  # actor, critic and their targets
            "normalizer": a.normalizer.state_dict(),
            "actor_optim": a.actor_optim.state_dict(),
            "critic_optim": a.critic_optim.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            "epoch": self.epoch,
            "env_steps": self.env_steps,
        }

    def save_checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` atomically (temp file + rename)."""
        path = self.run_dir / "checkpoint.pt"
        tmp = path.with_suffix(".pt.tmp")
        torch.save(self.state_dict(), tmp)
        tmp.replace(path)
        return path

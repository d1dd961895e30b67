"""The Baselines HER training loop: epochs of cycles of (collect, store, update, target update)."""

from __future__ import annotations

import logging
import math
import random
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.envs import EnvBase
from torchrl.objectives import SoftUpdate

from vds_torchrl.curriculum import Curriculum
from vds_torchrl.envs.factory import SUPPORTED_IDS, make_env
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.exploration import EpsilonGaussianExploration
from vds_torchrl.modules.networks import make_actor, make_critic, make_normalizer_module, make_policy
from vds_torchrl.objectives.ddpg import HERDDPGLoss
from vds_torchrl.replay.her import EpisodeMemmapStorage, EpisodeReplayBuffer, rollout_to_episodes
from vds_torchrl.trainers.checkpoint import (
    FILENAME,
    CheckpointError,
    load_checkpoint,
    resolve_checkpoint,
    rng_state,
    save_atomic,
    set_rng_state,
)
from vds_torchrl.trainers.metrics import MetricsWriter, truncate_metric_files

log = logging.getLogger(__name__)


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
        raise ConfigError(
            f"HER relabel probability {p} is outside [0, 1]; fix algo.her.replay_k or algo.her.relabel_probability"
        )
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
        return {
            "loss_critic": losses["loss_value"].detach(),
            "loss_actor": losses["loss_actor"].detach(),
            "q_mean": losses["pred_value"].mean().detach(),
        }


def build_agent(
    env: EnvBase, cfg: DictConfig, gamma: float, device: torch.device, keys: GoalKeys = DEFAULT_KEYS
) -> Agent:
    a = cfg.algo
    obs_dim, goal_dim, act_dim, max_u = env.observation_dim, env.goal_dim, env.action_dim, env.max_action
    normalizer = make_normalizer_module(
        obs_dim, goal_dim, a.normalizer.eps, a.normalizer.clip, a.normalizer.clip_obs, keys
    ).to(device)
    actor = make_actor(obs_dim, goal_dim, act_dim, max_u, a.hidden, a.layers, keys).to(device)
    critic = make_critic(obs_dim, goal_dim, act_dim, max_u, a.hidden, a.layers, keys).to(device)
    policy = make_policy(normalizer, actor)
    exploration = EpsilonGaussianExploration(max_u, a.exploration.noise_eps, a.exploration.random_eps, keys)
    explore_policy = TensorDictSequential(policy, exploration)
    loss = HERDDPGLoss(
        actor, critic, gamma=gamma, max_action=max_u, action_l2=a.action_l2, clip_return=a.clip_return, keys=keys
    )
    # fused Adam: one kernel for all parameters, ~8% off a 3x256 update on CPU
    actor_optim = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=a.lr_actor, fused=True)
    critic_optim = torch.optim.Adam(loss.value_network_params.values(True, True), lr=a.lr_critic, fused=True)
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
        env_kw = dict(
            num_envs=cfg.env.num_envs,
            max_episode_steps=cfg.env.max_episode_steps,
            device=self.device,
            keys=keys,
            workers=cfg.env.workers,
        )
        try:
            base_env = make_env(cfg.env.id, seed=cfg.seed, **env_kw)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        # evaluation seeds far from the training ones so the two never share goal streams
        self.eval_env = make_env(cfg.env.id, seed=cfg.seed + 1_000_003, **env_kw)
        self.T = base_env.max_episode_steps
        self.gamma = cfg.algo.gamma if cfg.algo.gamma is not None else 1.0 - 1.0 / self.T
        self.n_epochs = cfg.trainer.n_epochs or cfg.env.n_epochs
        self.n_cycles = cfg.trainer.n_cycles or cfg.env.n_cycles
        self.agent = build_agent(base_env, cfg, self.gamma, self.device, keys)
        self.replay = EpisodeReplayBuffer(
            cfg.algo.buffer_size,
            self.T,
            base_env.family,
            relabel_probability(cfg.algo.her),
            batch_size=cfg.algo.batch_size,
            keys=keys,
            device=self.device,
            storage=self._replay_storage(base_env),
        )
        self.curriculum = make_curriculum(
            cfg, env=base_env, agent=self.agent, replay=self.replay, gamma=self.gamma, device=self.device, keys=keys
        )
        self.base_env = base_env
        self.train_env = self.curriculum.wrap_env(base_env)
        self.epoch, self.env_steps = 0, 0
        self.progress = EpochProgress()
        self.wandb_run_id: str | None = None
        self.writer: MetricsWriter | None = None

    def _replay_storage(self, env: EnvBase):
        """In-memory storage, or a memory-mapped one in the run folder above the memory budget."""
        n_episodes = max(1, self.cfg.algo.buffer_size // self.T)
        floats_per_frame = env.observation_dim + 2 * env.goal_dim + env.action_dim
        nbytes = n_episodes * (self.T + 1) * (4 * floats_per_frame + 1)
        if nbytes <= self.cfg.algo.replay_memory_budget_gb * 2**30:
            return None
        scratch = self.run_dir / "replay_memmap"
        log.info(
            "replay buffer (%.1f GB) exceeds the %.1f GB budget: memory-mapped in %s",
            nbytes / 2**30,
            self.cfg.algo.replay_memory_budget_gb,
            scratch,
        )
        return EpisodeMemmapStorage(n_episodes, scratch_dir=str(scratch), device=self.device)

    # ------------------------------------------------------------------ collection
    @torch.no_grad()
    def collect(self) -> TensorDictBase:
        """One episode per training env with exploration; returns the ``[B, T]`` rollout."""
        rollout = self.train_env.rollout(self.T, self.agent.explore_policy, break_when_any_done=False)
        self.env_steps += rollout.numel()
        return rollout

    @torch.no_grad()
    def evaluate(self) -> tuple[float, float]:
        """Last-step success of deterministic rollouts on the env's own uniform goals.

        Also returns the share of those goals already met at the first step (FetchPush: ~0.09
        of its goals lie within 5 cm of the object at reset), the score of a policy that does nothing.
        """
        successes, at_start = [], []
        for _ in range(self.cfg.trainer.n_test_rollouts):
            r = self.eval_env.rollout(self.T, self.agent.policy, break_when_any_done=False)
            successes.append(r.get(("next", self.keys.is_success))[:, -1].double())
            achieved, desired = r.get(self.keys.achieved_goal)[:, 0], r.get(self.keys.desired_goal)[:, 0]
            at_start.append(self.eval_env.family.success(achieved, desired).reshape(-1).double())
        # float64: 18/20 must read 0.9, not 0.8999999761
        return torch.cat(successes).mean().item(), torch.cat(at_start).mean().item()

    def store(self, rollout: TensorDictBase) -> None:
        """Store whole episodes, then update the normaliser as Baselines does (on HER samples of them)."""
        rows = self.replay.extend(rollout_to_episodes(rollout, self.keys))
        sample = self.replay.sample_from(torch.as_tensor(rows, device=self.device).view(-1), rollout.numel())
        self.agent.normalizer.module.update(sample.get(self.keys.observation), sample.get(self.keys.desired_goal))

    # ------------------------------------------------------------------ loop
    def run_cycle(self, progress: EpochProgress) -> None:
        """Collect, store, update, let the curriculum learn, update targets."""
        t0 = time.perf_counter()
        rollout = self.collect()
        progress.train_success.append(rollout.get(("next", self.keys.is_success))[:, -1].double().mean().item())
        self.store(rollout)
        t1 = time.perf_counter()
        sums: dict[str, torch.Tensor] = {}
        for _ in range(self.cfg.algo.n_batches):
            for key, value in self.agent.update(self.replay.sample()).items():
                sums[key] = sums.get(key, 0.0) + value
        t2 = time.perf_counter()
        curr_stats = self.curriculum.train_cycle(self.replay)
        self.agent.target_updater.step()
        t3 = time.perf_counter()
        for key, value in {
            **{k: float(v) for k, v in sums.items()},
            **{f"curriculum/{k}": float(v) for k, v in curr_stats.items()},
        }.items():
            if not math.isfinite(value):
                raise NonFiniteError(
                    f"non-finite {key} ({value}) at epoch {self.epoch + 1}, cycle {progress.cycle + 1}; "
                    f"the last good checkpoint {self.run_dir / FILENAME} is kept"
                )
        for key, value in sums.items():
            progress.sums[f"train/{key}"] = progress.sums.get(f"train/{key}", 0.0) + float(value)
            progress.counts[f"train/{key}"] = progress.counts.get(f"train/{key}", 0) + self.cfg.algo.n_batches
        for key, value in curr_stats.items():
            progress.sums[f"curriculum/{key}"] = progress.sums.get(f"curriculum/{key}", 0.0) + float(value)
            progress.counts[f"curriculum/{key}"] = progress.counts.get(f"curriculum/{key}", 0) + 1
        progress.times["time/collect_s"] = progress.times.get("time/collect_s", 0.0) + t1 - t0
        progress.times["time/update_s"] = progress.times.get("time/update_s", 0.0) + t2 - t1
        progress.times["time/curriculum_s"] = progress.times.get("time/curriculum_s", 0.0) + t3 - t2
        progress.cycle += 1

    def train_epoch(self) -> dict[str, float]:
        """Run the rest of the current epoch (no files written); returns its metrics."""
        t_epoch = time.perf_counter()
        while self.progress.cycle < self.n_cycles:
            self.run_cycle(self.progress)
        metrics = self.finish_epoch(self.progress, t_epoch)
        self.progress = EpochProgress()
        return metrics

    def finish_epoch(self, progress: EpochProgress, t_epoch: float) -> dict[str, float]:
        t_eval = time.perf_counter()
        eval_success, eval_success_at_start = self.evaluate()
        t_end = time.perf_counter()
        self.epoch += 1
        metrics: dict[str, float] = {
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "eval/success_rate": eval_success,
            "eval/success_at_start": eval_success_at_start,
            "train/success_rate": float(np.mean(progress.train_success)) if progress.train_success else float("nan"),
        }
        metrics.update({k: progress.sums[k] / max(1, progress.counts[k]) for k in progress.sums})
        metrics.update({f"curriculum/{k}": v for k, v in self.curriculum.epoch_metrics().items()})
        metrics.update(progress.times)
        epoch_s = t_end - t_epoch + progress.elapsed_before
        metrics.update(
            {
                "time/epoch_s": epoch_s,
                "time/eval_s": t_end - t_eval,
                "time/env_steps_per_s": self.n_cycles * self.T * self.cfg.env.num_envs / epoch_s,
            }
        )
        return metrics

    def make_writer(self) -> MetricsWriter:
        cfg = self.cfg
        wandb_kwargs = None
        if cfg.logger.backend == "wandb":
            group = cfg.logger.group or f"{cfg.env.name}-{cfg.curriculum.name}"
            wandb_kwargs = dict(
                name=f"{cfg.env.name}-{cfg.curriculum.name}-seed{cfg.seed}",
                project=cfg.logger.project,
                entity=cfg.logger.entity,
                mode=cfg.logger.mode,
                group=group,
                tags=list(cfg.logger.tags),
                job_type="train",
                config=OmegaConf.to_container(cfg, resolve=True),
            )
            if self.wandb_run_id:
                wandb_kwargs["id"] = self.wandb_run_id  # resume the same wandb run
        return MetricsWriter(self.run_dir, cfg.logger.backend, wandb_kwargs)

    def train(self) -> list[dict[str, float]]:
        """Run the remaining epochs; returns their metrics (also written to the run folder).

        SIGINT/SIGTERM finish the current cycle, write a checkpoint and stop (exit via
        :class:`Interrupted`); ``vds-train resume=<run dir>`` continues from there.
        """
        self.writer = self.writer or self.make_writer()
        if self.writer.wandb_run_id:
            self.wandb_run_id = self.writer.wandb_run_id
        history = []
        bar = None
        if self.cfg.trainer.progress_bar:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=self.n_epochs * self.n_cycles,
                initial=self.epoch * self.n_cycles + self.progress.cycle,
                desc=f"{self.cfg.env.name}/{self.curriculum.name}",
                unit="cycle",
            )
        self._stop_signal = None
        previous = _install_signal_handlers(self._on_signal)
        t_start, steps_start = time.perf_counter(), self.env_steps
        try:
            while self.epoch < self.n_epochs:
                t_epoch = time.perf_counter()
                while self.progress.cycle < self.n_cycles:
                    self.run_cycle(self.progress)
                    if bar is not None:
                        bar.update(1)
                        rate = (self.env_steps - steps_start) / max(1e-9, time.perf_counter() - t_start)
                        bar.set_postfix(
                            steps_per_s=f"{rate:.0f}", train_success=f"{np.mean(self.progress.train_success):.2f}"
                        )
                    if self._stop_signal is not None:
                        self.progress.elapsed_before += time.perf_counter() - t_epoch
                        path = self.save_checkpoint()
                        raise Interrupted(
                            f"stopped by {self._stop_signal}; checkpoint {path}; continue with: vds-train resume={self.run_dir}"
                        )
                metrics = self.finish_epoch(self.progress, t_epoch)
                self.progress = EpochProgress()
                self.writer.log(metrics)
                history.append(metrics)
                msg = (
                    f"epoch {metrics['epoch']} | env_steps {metrics['env_steps']} | eval/success_rate "
                    f"{metrics['eval/success_rate']:.3f} | {metrics['time/env_steps_per_s']:.0f} steps/s"
                )
                (bar.write if bar is not None else print)(msg)
                viz_every = self.cfg.viz.every
                if viz_every and (self.epoch % viz_every == 0 or self.epoch == self.n_epochs):
                    self.render_figures()
                every = self.cfg.trainer.checkpoint_every
                if (every and self.epoch % every == 0) or self.epoch == self.n_epochs:
                    self.save_checkpoint()
        finally:
            _restore_signal_handlers(previous)
            if bar is not None:
                bar.close()
            self.writer.close()
        return history

    def render_figures(self) -> list[Path]:
        """Goal-space figures of the current policy/curriculum into ``<run>/figures`` (and wandb)."""
        from vds_torchrl.viz.heatmaps import render_goal_figures

        paths = render_goal_figures(self, self.run_dir / "figures", self.epoch, grid=self.cfg.viz.grid)
        if paths and self.writer is not None:
            # one wandb key for every epoch, so wandb shows a step slider
            self.writer.log_images({"goal_space": paths[-1]}, step=self.env_steps)
        return paths

    def _on_signal(self, signum, frame) -> None:
        self._stop_signal = signal.Signals(signum).name

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue this run exactly (tensors and plain values only)."""
        a = self.agent
        n = len(self.replay)
        replay_rows = self.replay._storage._storage[:n].to_dict() if n else {}
        return {
            "config": OmegaConf.to_yaml(self.cfg, resolve=True),
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "progress": self.progress.state_dict(),
            "wandb_run_id": self.wandb_run_id,
            "loss": a.loss.state_dict(),  # actor, critic and their target copies
            "normalizer": a.normalizer.state_dict(),
            "actor_optim": a.actor_optim.state_dict(),
            "critic_optim": a.critic_optim.state_dict(),
            "replay": {"rows": replay_rows, "n": n, "writer": self.replay._writer.state_dict()},
            "curriculum": self.curriculum.state_dict(),
            "rng": {
                "global": rng_state(),
                "train_env": self.base_env.rng_state(),
                "eval_env": self.eval_env.rng_state(),
            },
        }

    def load_state_dict(self, state: dict) -> None:
        a = self.agent
        try:
            a.loss.load_state_dict(state["loss"])
            a.normalizer.load_state_dict(state["normalizer"])
            a.actor_optim.load_state_dict(state["actor_optim"])
            a.critic_optim.load_state_dict(state["critic_optim"])
            replay = state["replay"]
            self.replay.empty()
            if replay["n"]:
                rows = TensorDict(replay["rows"], batch_size=[replay["n"], self.T + 1], device=self.device)
                self.replay.extend(rows)
            self.replay._writer.load_state_dict(replay["writer"])
            self.curriculum.load_state_dict(state["curriculum"])
            self.epoch, self.env_steps = int(state["epoch"]), int(state["env_steps"])
            self.progress = EpochProgress.from_state(state["progress"])
            self.wandb_run_id = state.get("wandb_run_id")
            set_rng_state(state["rng"]["global"])
            self.base_env.set_rng_state(state["rng"]["train_env"])
            self.eval_env.set_rng_state(state["rng"]["eval_env"])
        except (KeyError, RuntimeError, ValueError) as err:
            raise CheckpointError(
                f"checkpoint does not match this run's config ({type(err).__name__}: {str(err)[:200]})"
            ) from None

    def save_checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` atomically; on failure (e.g. disk full) the previous one stays."""
        path = self.run_dir / FILENAME
        try:
            return save_atomic(self.state_dict(), path)
        except OSError as err:
            log.error("could not write checkpoint %s (%s); the previous checkpoint is intact", path, err)
            raise

    def close(self) -> None:
        """Shut the envs down (worker processes of ``env.workers=true`` included)."""
        for env in (self.base_env, self.eval_env):  # TransformedEnv.close would not reach the base env
            env.close(raise_if_closed=False)

    def resume_from(self, path: str | Path) -> None:
        """Load a checkpoint and cut the run folder's metric files back to its epoch."""
        path = resolve_checkpoint(path)
        self.load_state_dict(load_checkpoint(path))
        truncate_metric_files(self.run_dir, self.epoch)
        log.info("resumed %s at epoch %d, cycle %d", path, self.epoch, self.progress.cycle)


@dataclass
class EpochProgress:
    """Accumulators of the epoch in progress (checkpointed, so a stopped epoch can continue)."""

    cycle: int = 0
    train_success: list = field(default_factory=list)
    sums: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    elapsed_before: float = 0.0

    def state_dict(self) -> dict:
        return {
            "cycle": self.cycle,
            "train_success": list(self.train_success),
            "sums": dict(self.sums),
            "counts": dict(self.counts),
            "times": dict(self.times),
            "elapsed_before": self.elapsed_before,
        }

    @classmethod
    def from_state(cls, state: dict) -> EpochProgress:
        return cls(**state)


class Interrupted(RuntimeError):
    """Stopped by SIGINT/SIGTERM after writing a checkpoint."""


class NonFiniteError(RuntimeError):
    """A loss or value became NaN/inf; the message names it and the epoch."""


def _install_signal_handlers(handler):
    if threading.current_thread() is not threading.main_thread():
        return None
    return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}


def _restore_signal_handlers(previous) -> None:
    for sig, old in (previous or {}).items():
        signal.signal(sig, old)

"""The training loop of Baselines HER, written once: epochs of cycles of collect, store, update.

``vds-train``, the tests and the benchmarks all run :meth:`Trainer.train`. Per cycle: one
episode per training env (a torchrl collector over the curriculum-wrapped env), stored whole,
normaliser update on HER samples of them, ``algo.n_batches`` agent updates, the curriculum's
learning step, one target update (none where the agent updates its targets itself,
``algo.target_update_every > 0``). ``algo.warmup_steps``: no agent updates (nor target
updates) in cycles that end before that many env steps; ``algo.random_steps``: uniformly
random actions in the cycles that start before that many. Per epoch: deterministic evaluation
on the env's own goals, the metrics, then the callbacks (checkpoints, figures, progress).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from vds_torchrl.config import BatchDraw, NormalizerSource
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.replay.her import rollout_to_episodes
from vds_torchrl.trainers.builders import build_components, make_exploring_policy
from vds_torchrl.trainers.callbacks import Callback, default_callbacks
from vds_torchrl.trainers.checkpoint import FILENAME, load_checkpoint, resolve_checkpoint, save_atomic
from vds_torchrl.trainers.collector import EpisodeCollector
from vds_torchrl.trainers.metrics import make_metrics_sink, truncate_metric_files
from vds_torchrl.trainers.state import EpochProgress, load_run_state, run_state

log = logging.getLogger(__name__)


class NonFiniteError(RuntimeError):
    """A loss or value became NaN/inf; the message names it and the epoch."""


class Trainer:
    """Epoch/cycle/batch schedule of Baselines HER (SPEC section 2) over components built from ``cfg``.

    ``callbacks`` default to :func:`~vds_torchrl.trainers.callbacks.default_callbacks` (progress
    bar, checkpoints, signal handling); pass a list to replace them.
    """

    def __init__(
        self,
        cfg: DictConfig,
        run_dir: str | Path,
        keys: GoalKeys = DEFAULT_KEYS,
        callbacks: Iterable[Callback] | None = None,
    ) -> None:
        self.cfg, self.keys, self.run_dir = cfg, keys, Path(run_dir)
        c = build_components(cfg, self.run_dir, keys)
        self.device, self.gamma, self.autocast = c.device, c.gamma, c.autocast
        self.base_env, self.eval_env = c.train_env, c.eval_env
        self.agent, self.replay, self.curriculum = c.agent, c.replay, c.curriculum
        self.T = self.base_env.max_episode_steps
        self.n_epochs, self.n_cycles = int(cfg.trainer.n_epochs), int(cfg.trainer.n_cycles)
        process = None
        if cfg.trainer.overlap:  # the envs step in a collector process; the curriculum wraps its proxy here
            from vds_torchrl.trainers.overlap import CollectorProcess, RemoteGoalEnv

            process = CollectorProcess(cfg, keys, self.device)
            self.base_env = RemoteGoalEnv(self.base_env, process)
        self.train_env = self.curriculum.wrap_env(self.base_env)
        policy, self.random_phase = make_exploring_policy(cfg, self.agent, self.base_env, keys)
        if process is None:
            self.collector = EpisodeCollector(self.train_env, policy, self.T)
        else:
            from vds_torchrl.trainers.overlap import OverlappedCollector

            self.collector = OverlappedCollector(self.train_env, process, self.agent.explore_policy, self.T)
        self.callbacks = list(default_callbacks(cfg) if callbacks is None else callbacks)
        self.epoch, self.env_steps = 0, 0
        self.progress = EpochProgress()
        self.wandb_run_id: str | None = None
        self.logger = None  # the metrics sink, open while train() runs
        self._t_epoch: float | None = None

    # ------------------------------------------------------------------ one cycle
    def _random_actions(self) -> bool:
        """Whether the episodes starting now take uniformly random actions (``algo.random_steps``)."""
        active = self.env_steps < self.cfg.algo.random_steps
        if self.random_phase is not None:
            self.random_phase.active = active
        return active

    def collect(self) -> TensorDictBase:
        """One episode per training env with exploration; returns the ``[B, T]`` rollout.

        With ``trainer.overlap`` these are the episodes the collector process stepped during the
        previous cycle (this waits for the rest of them); :meth:`run_cycle` starts the next ones.
        """
        rollout = self.collector.collect(self._random_actions())
        self.env_steps += rollout.numel()
        return rollout

    def store(self, rollout: TensorDictBase) -> None:
        """Store whole episodes, then update the normaliser from them (``algo.normalizer.source``).

        ``her_samples`` (Baselines): HER samples of the new episodes, so goal statistics include the
        relabelled goals; ``visited`` (mrl): the observations and desired goals the envs visited.
        """
        rows = self.replay.extend(rollout_to_episodes(rollout, self.keys))
        if self.cfg.algo.normalizer.source == NormalizerSource.visited:
            source = rollout
        else:
            source = self.replay.sample_from(torch.as_tensor(rows, device=self.device).view(-1), rollout.numel())
        self.agent.update_normalizer(source.get(self.keys.observation), source.get(self.keys.desired_goal))

    def update(self, n: int | None = None) -> dict[str, float]:
        """``n`` (default ``algo.n_batches``) agent updates; their mean losses (none before ``algo.warmup_steps``)."""
        if self.env_steps < self.cfg.algo.warmup_steps:
            return {}
        n = self.cfg.algo.n_batches if n is None else n
        if self.cfg.algo.batch_draw == BatchDraw.per_cycle:  # one draw: nothing is stored while they are used
            batches = self.replay.sample_batches(n)
        else:
            batches = (self.replay.sample() for _ in range(n))
        losses = [self.agent.update(batch) for batch in batches]
        return {k: v.item() for k, v in torch.stack(losses).mean().items()}

    def run_cycle(self, progress: EpochProgress | None = None) -> None:
        """Collect, store, update, let the curriculum learn, update targets."""
        progress = self.progress if progress is None else progress
        t0 = time.perf_counter()
        rollout = self.collect()  # the collector runs without gradients
        progress.train_success.append(rollout.get(("next", self.keys.is_success))[:, -1].double().mean().item())
        self.curriculum.observe(rollout)  # teachers learn from the finished episodes
        self.collector.start_next(self._random_actions())  # overlap: the next episodes step during the updates
        self.store(rollout)
        t1 = time.perf_counter()
        losses = self.update()
        t2 = time.perf_counter()
        curriculum_stats = {k: float(v) for k, v in self.curriculum.train_cycle(self.replay).items()}
        if losses and not getattr(self.agent, "target_update_every", 0):  # else the agent's own schedule
            self.agent.target_updater.step()
        t3 = time.perf_counter()
        for key, value in {**losses, **{f"curriculum/{k}": v for k, v in curriculum_stats.items()}}.items():
            if not math.isfinite(value):
                raise NonFiniteError(
                    f"non-finite {key} ({value}) at epoch {self.epoch + 1}, cycle {progress.cycle + 1}; "
                    f"the last good checkpoint {self.run_dir / FILENAME} is kept"
                )
        progress.add("train", losses, self.cfg.algo.n_batches)
        progress.add("curriculum", curriculum_stats, 1)
        # the main process's share of collection: resets, goal choice, stepping (with overlap: waiting for
        # the worker, then the next episodes' resets and goals), storing
        progress.add_time("time/collect_s", t1 - t0)
        progress.add_time("time/update_s", t2 - t1)
        progress.add_time("time/curriculum_s", t3 - t2)
        progress.cycle += 1

    # ------------------------------------------------------------------ evaluation and epoch metrics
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

    def finish_epoch(self, progress: EpochProgress, t_epoch: float) -> dict[str, float]:
        """Evaluate and turn the epoch's accumulators into its metrics."""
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

    # ------------------------------------------------------------------ the loop
    def train(self, epochs: int | None = None) -> list[dict[str, float]]:
        """Run the remaining epochs (at most ``epochs`` of them); returns their metrics.

        Metrics go to ``metrics.jsonl`` and the ``logger.backends`` sinks. SIGINT/SIGTERM finish
        the current cycle, write a checkpoint and stop (:class:`~vds_torchrl.trainers.callbacks.Interrupted`);
        ``vds-train resume=<run dir>`` continues from there.
        """
        last = self.n_epochs if epochs is None else min(self.n_epochs, self.epoch + epochs)
        self.logger = make_metrics_sink(self.cfg, self.run_dir, self.wandb_run_id)
        self.wandb_run_id = self.logger.wandb_run_id or self.wandb_run_id
        history = []
        try:
            self._call("on_train_start")
            while self.epoch < last:
                self._t_epoch = time.perf_counter()
                while self.progress.cycle < self.n_cycles:
                    self.run_cycle(self.progress)
                    self._call("on_cycle_end")
                metrics = self.finish_epoch(self.progress, self._t_epoch)
                self.progress, self._t_epoch = EpochProgress(), None
                self.logger.log(metrics)
                history.append(metrics)
                self._call("on_epoch_end", metrics)
        finally:
            self._call("on_train_end")
            self.logger.close()
        return history

    def _call(self, hook: str, *args) -> None:
        for callback in self.callbacks:
            getattr(callback, hook)(self, *args)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue this run exactly (tensors and plain values only)."""
        return run_state(self)

    def load_state_dict(self, state: dict) -> None:
        load_run_state(self, state)

    def save_checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` atomically; on failure (e.g. disk full) the previous one stays."""
        path = self.run_dir / FILENAME
        if self._t_epoch is not None:  # stopped mid-epoch: the time spent so far belongs to the epoch
            now = time.perf_counter()
            self.progress.elapsed_before += now - self._t_epoch
            self._t_epoch = now
        try:
            return save_atomic(self.state_dict(), path)
        except OSError as err:
            log.error("could not write checkpoint %s (%s); the previous checkpoint is intact", path, err)
            raise

    def resume_from(self, path: str | Path) -> None:
        """Load a checkpoint and cut the run folder's metric files back to its epoch."""
        path = resolve_checkpoint(path)
        self.load_state_dict(load_checkpoint(path))
        truncate_metric_files(self.run_dir, self.epoch, self.env_steps)
        log.info("resumed %s at epoch %d, cycle %d", path, self.epoch, self.progress.cycle)

    def close(self) -> None:
        """Shut the collector and the envs down (worker processes of ``env.workers=true`` and
        ``trainer.overlap=true`` included)."""
        self.collector.shutdown()
        for env in (self.base_env, self.eval_env):  # TransformedEnv.close would not reach the base env
            env.close(raise_if_closed=False)

"""Side jobs of the training loop as callbacks: progress bar, checkpoints, signals, the run record.

The loop calls, in order of the list it is given: ``on_train_start`` once, ``on_cycle_end``
after every cycle, ``on_epoch_end`` after every epoch's evaluation and metrics, and
``on_train_end`` once (also when the run stops early). Figures are a callback of ``viz``
(:class:`vds_torchrl.viz.callbacks.GoalFigures`), so this package never imports plotting code.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from datetime import datetime, timezone

import numpy as np

from vds_torchrl.machine import machine_info

#: one JSON line per start of a run (fresh or resumed), in its folder: see :class:`RunRecord`
RUN_INFO = "run_info.jsonl"


class Callback:
    """No-op hooks; subclasses override the ones they need. ``trainer`` is the running :class:`Trainer`."""

    def on_train_start(self, trainer) -> None:
        pass

    def on_cycle_end(self, trainer) -> None:
        pass

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        pass

    def on_train_end(self, trainer) -> None:
        pass


class Interrupted(RuntimeError):
    """Stopped by SIGINT/SIGTERM after writing a checkpoint."""


def epoch_line(metrics: dict[str, float]) -> str:
    return (
        f"epoch {metrics['epoch']} | env_steps {metrics['env_steps']} | eval/success_rate "
        f"{metrics['eval/success_rate']:.3f} | {metrics['time/env_steps_per_s']:.0f} steps/s"
    )


class PrintEpochs(Callback):
    """One line per epoch on stdout (``trainer.progress_bar=false``)."""

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        print(epoch_line(metrics), flush=True)


class ProgressBar(Callback):
    """tqdm bar over cycles with steps/s and train success; the epoch lines are written through it."""

    def on_train_start(self, trainer) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=trainer.n_epochs * trainer.n_cycles,
            initial=trainer.epoch * trainer.n_cycles + trainer.progress.cycle,
            desc=f"{trainer.cfg.env.name}/{trainer.curriculum.name}",
            unit="cycle",
        )
        self._t0, self._steps0 = time.perf_counter(), trainer.env_steps

    def on_cycle_end(self, trainer) -> None:
        self.bar.update(1)
        rate = (trainer.env_steps - self._steps0) / max(1e-9, time.perf_counter() - self._t0)
        self.bar.set_postfix(steps_per_s=f"{rate:.0f}", train_success=f"{np.mean(trainer.progress.train_success):.2f}")

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        self.bar.write(epoch_line(metrics))

    def on_train_end(self, trainer) -> None:
        self.bar.close()


def epoch_due(trainer, every: int) -> bool:
    """The cadence of the epoch side jobs: every ``every`` epochs (0: never mid-run) and after the last."""
    return bool(every and trainer.epoch % every == 0) or trainer.epoch == trainer.n_epochs


class Checkpointer(Callback):
    """Write ``checkpoint.pt`` every ``every`` epochs (0: never mid-run) and after the last one."""

    def __init__(self, every: int) -> None:
        self.every = int(every)

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        if epoch_due(trainer, self.every):
            trainer.save_checkpoint()


class StopOnSignal(Callback):
    """SIGINT/SIGTERM finish the current cycle, write a checkpoint and stop with :class:`Interrupted`.

    A signal during an epoch's end (evaluation, checkpoint, figures) stops the run once that epoch's
    side jobs are done, the last epoch's too (else a sweep would start its next run): it comes after
    them in :func:`default_callbacks`.
    """

    def on_train_start(self, trainer) -> None:
        self.received: str | None = None
        self._previous = {}
        if threading.current_thread() is threading.main_thread():  # signals only reach the main thread
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        self.received = signal.Signals(signum).name

    def _stop_if_signalled(self, trainer) -> None:
        if self.received is not None:
            path = trainer.save_checkpoint()
            raise Interrupted(
                f"stopped by {self.received}; checkpoint {path}; continue with: vds-train resume={trainer.run_dir}"
            )

    def on_cycle_end(self, trainer) -> None:
        self._stop_if_signalled(trainer)

    def on_epoch_end(self, trainer, metrics: dict[str, float]) -> None:
        self._stop_if_signalled(trainer)

    def on_train_end(self, trainer) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous = {}


class RunRecord(Callback):
    """Append to ``run_info.jsonl`` at every start: the epoch it starts from, the device, the precision
    the networks really run in, and the machine (:func:`~vds_torchrl.machine.machine_info`).

    ``trainer.precision=auto`` is bf16 on one CPU and fp32 on another, and a run resumed in a later
    session may continue on another machine: the config alone does not say how a run was made.
    """

    def on_train_start(self, trainer) -> None:
        record = {
            "start_epoch": trainer.epoch,
            "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "device": str(trainer.device),
            "precision": trainer.autocast.name,
            "precision_option": str(trainer.cfg.trainer.precision),
            **machine_info(),
        }
        with open(trainer.run_dir / RUN_INFO, "a") as f:
            f.write(json.dumps(record) + "\n")


def default_callbacks(cfg, side_jobs: tuple[Callback, ...] = ()) -> list[Callback]:
    """The trainer's own side jobs for ``cfg.trainer``, with the caller's ``side_jobs`` (figures, see ``viz``)
    before :class:`StopOnSignal`, so a signal stops the run after an epoch's side jobs, not between them."""
    callbacks: list[Callback] = [ProgressBar() if cfg.trainer.progress_bar else PrintEpochs()]
    return [*callbacks, Checkpointer(cfg.trainer.checkpoint_every), *side_jobs, StopOnSignal(), RunRecord()]

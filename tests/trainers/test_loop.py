"""The one loop: its callback protocol and its torchrl collector."""

from __future__ import annotations

import json

import pytest
import torch

from vds_torchrl.modules.precision import bf16_is_fast
from vds_torchrl.trainers import Callback, Trainer
from vds_torchrl.trainers.callbacks import RUN_INFO, Checkpointer, RunRecord, default_callbacks
from vds_torchrl.trainers.checkpoint import load_checkpoint


class Recorder(Callback):
    def __init__(self, fail_at_cycle: int | None = None) -> None:
        self.calls: list[tuple[str, int, int]] = []
        self.fail_at_cycle = fail_at_cycle

    def _log(self, hook, trainer):
        self.calls.append((hook, trainer.epoch, trainer.progress.cycle))

    def on_train_start(self, trainer):
        self._log("start", trainer)

    def on_cycle_end(self, trainer):
        self._log("cycle", trainer)
        if self.fail_at_cycle is not None and len([c for c in self.calls if c[0] == "cycle"]) == self.fail_at_cycle:
            raise RuntimeError("boom")

    def on_epoch_end(self, trainer, metrics):
        assert metrics["epoch"] == trainer.epoch
        self._log("epoch", trainer)

    def on_train_end(self, trainer):
        self._log("end", trainer)


def test_hooks_run_in_order_with_the_loop_state(compose, tiny, tmp_path):
    cfg = compose([*tiny, "env=maze_a", "trainer.n_epochs=2", "trainer.n_cycles=3"])
    rec = Recorder()
    Trainer(cfg, tmp_path, callbacks=[rec]).train()
    cycles = [("cycle", e, c) for e in range(2) for c in (1, 2, 3)]
    expected = [("start", 0, 0), *cycles[:3], ("epoch", 1, 0), *cycles[3:], ("epoch", 2, 0), ("end", 2, 0)]
    assert rec.calls == expected
    assert not (tmp_path / "checkpoint.pt").exists()  # no Checkpointer given: no side job runs


def test_train_end_runs_when_a_cycle_fails(compose, tiny, tmp_path):
    rec = Recorder(fail_at_cycle=2)
    with pytest.raises(RuntimeError, match="boom"):
        Trainer(compose([*tiny, "env=maze_a"]), tmp_path, callbacks=[rec]).train()
    assert rec.calls[-1][0] == "end"


def test_epochs_argument_runs_that_many_more(compose, tiny, tmp_path):
    trainer = Trainer(compose([*tiny, "env=maze_a", "trainer.n_epochs=3"]), tmp_path, callbacks=[])
    assert [m["epoch"] for m in trainer.train(epochs=1)] == [1]
    assert [m["epoch"] for m in trainer.train(epochs=5)] == [2, 3]  # never past trainer.n_epochs


@pytest.mark.parametrize(("every", "written_after"), [(2, [2, 3]), (0, [3])])
def test_checkpoint_cadence(compose, tiny, tmp_path, every, written_after):
    trainer = Trainer(compose([*tiny, "env=maze_a", "trainer.n_epochs=3"]), tmp_path, callbacks=[])
    saved = []
    trainer.save_checkpoint = lambda: saved.append(trainer.epoch)
    trainer.callbacks = [Checkpointer(every)]
    trainer.train()
    assert saved == written_after


def test_default_callbacks_follow_the_config(compose):
    names = [type(c).__name__ for c in default_callbacks(compose(["trainer.progress_bar=false"]), (Callback(),))]
    assert names == ["PrintEpochs", "Checkpointer", "Callback", "StopOnSignal", "RunRecord"]
    assert type(default_callbacks(compose([]))[0]).__name__ == "ProgressBar"


def test_a_signal_during_the_last_epochs_end_stops_the_run_after_its_side_jobs(compose, tiny, tmp_path):
    """SIGTERM while the last epoch's side jobs run (e.g. its figures) is not dropped: the run stops with a
    checkpoint, so a sweep that forwarded the signal does not launch its next run; the side jobs finish first."""
    import os
    import signal

    from vds_torchrl.trainers.callbacks import Interrupted

    class TermDuringFigures(Callback):  # a side job that the signal interrupts
        epochs: list[int] = []

        def on_epoch_end(self, trainer, metrics):
            if trainer.epoch == 2:
                os.kill(os.getpid(), signal.SIGTERM)
            self.epochs.append(trainer.epoch)

    cfg = compose(
        [*tiny, "env=maze_a", "trainer.n_epochs=2", "trainer.progress_bar=false", "trainer.checkpoint_every=0"]
    )
    callbacks = default_callbacks(cfg, side_jobs=(TermDuringFigures(),))
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted, match="stopped by SIGTERM"):
        Trainer(cfg, tmp_path, callbacks=callbacks).train()
    assert TermDuringFigures.epochs == [1, 2]
    assert load_checkpoint(tmp_path / "checkpoint.pt")["epoch"] == 2
    assert signal.getsignal(signal.SIGTERM) == before  # the handlers are put back


def test_run_record_says_how_each_start_of_a_run_was_made(compose, tiny, tmp_path):
    """Every start, fresh or resumed, appends a line with the precision the networks really use
    (``auto`` resolved on this CPU), the epoch it starts from, and the machine."""
    cfg = compose([*tiny, "env=maze_a", "trainer.n_epochs=2", "trainer.precision=auto"])
    Trainer(cfg, tmp_path, callbacks=[Checkpointer(1), RunRecord()]).train(epochs=1)
    resumed = Trainer(cfg, tmp_path, callbacks=[RunRecord()])
    resumed.resume_from(tmp_path / "checkpoint.pt")
    resumed.train()
    records = [json.loads(line) for line in (tmp_path / RUN_INFO).read_text().splitlines()]
    assert [r["start_epoch"] for r in records] == [0, 1]
    expected = "bf16" if bf16_is_fast(torch.device("cpu")) else "fp32"
    assert {(r["precision"], r["precision_option"], r["device"]) for r in records} == {(expected, "auto", "cpu")}
    assert records[0]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()


@pytest.mark.parametrize("curriculum", ["uniform", "vds"])
def test_collector_batches_equal_env_rollouts(compose, tiny, tmp_path, curriculum):
    """Each collector batch is one whole episode per env, reset at the batch's start, exactly as
    ``env.rollout(T)`` gives it (same data, same RNG use). A collector that reset at the end of a
    batch (torchrl's default) or probed the policy would shift every later draw."""
    cfg = compose([*tiny, "env=maze_a", f"curriculum={curriculum}", "curriculum.n_candidates=16", "seed=4"])
    batches = {}
    for mode in ("rollout", "collector"):
        t = Trainer(cfg, tmp_path / mode, callbacks=[])
        if mode == "rollout":
            batches[mode] = [
                t.train_env.rollout(t.T, t.agent.explore_policy, break_when_any_done=False) for _ in range(3)
            ]
        else:
            batches[mode] = [t.collector.collect() for _ in range(3)]
        batches[mode].append(torch.rand(4))  # the global stream after three batches
        t.close()
    for ours, ref in zip(batches["collector"][:3], batches["rollout"][:3]):
        assert ours.batch_size == ref.batch_size == torch.Size([cfg.env.num_envs, cfg.env.max_episode_steps])
        assert set(ours.keys(True, True)) == set(ref.keys(True, True))
        for key in ref.keys(True, True):
            assert torch.equal(ours.get(key), ref.get(key)), key
        assert ours.get(("next", "done"))[:, -1].all() and not ours.get(("next", "done"))[:, :-1].any()
    assert torch.equal(batches["collector"][3], batches["rollout"][3])


def test_collector_adds_no_env_layer_and_leaves_no_hook(compose, tiny, tmp_path):
    """The reset deferral rides on the innermost env only while a batch is collected: no extra
    TransformedEnv per step (~8% of a FetchPush step), and the env behaves as before outside ``collect``."""
    cfg = compose([*tiny, "env=maze_a", "curriculum=vds", "curriculum.n_candidates=16"])
    t = Trainer(cfg, tmp_path, callbacks=[])
    assert t.collector.env is t.train_env
    batch = t.collector.collect()
    assert batch.get(("next", "done"))[:, -1].all()
    assert "_post_step_mdp_hooks" not in t.base_env.__dict__
    t.close()

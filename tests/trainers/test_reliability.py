"""Checkpoints, exact resume, safe loading and run guards."""

from __future__ import annotations

import errno
import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from vds_torchrl.trainers import NonFiniteError, Trainer
from vds_torchrl.trainers import checkpoint as ckpt
from vds_torchrl.trainers.checkpoint import CheckpointError, load_checkpoint

# a maze run long enough to be killed in the middle of an epoch (~1-2 s per epoch)
LONG_TINY = [
    "env=maze_a",
    "logger=none",
    "algo.hidden=32",
    "algo.n_batches=10",
    "algo.batch_size=64",
    "trainer.n_cycles=12",
    "trainer.n_epochs=3",
    "trainer.n_test_rollouts=1",
    "trainer.progress_bar=false",
    "curriculum.n_candidates=16",
    "curriculum.ensemble_batch_size=32",
    "curriculum.ensemble_n_batches=2",
]


def cli(*args: str, **kw) -> list[str]:
    return [sys.executable, "-m", "vds_torchrl.cli", *args]


def wait_for_first_epoch(run_dir, timeout: float = 300) -> None:
    """Block until the run in ``run_dir`` has written its first complete metrics line."""
    metrics = run_dir / "metrics.jsonl"
    deadline = time.time() + timeout
    while time.time() < deadline and not (metrics.exists() and metrics.read_text().count("\n") >= 1):
        time.sleep(0.05)


def resume(run_dir, log_dir, env) -> subprocess.CompletedProcess:
    """``vds-train resume=<run_dir>`` to the end; Hydra's own log folder goes to ``log_dir``."""
    out = subprocess.run(
        cli(f"resume={run_dir}", f"hydra.run.dir={log_dir}"), env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out


def read_metrics(run_dir) -> list[dict]:
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]


def assert_same_tensors(a: dict, b: dict) -> None:
    """Two state dicts hold the same keys, in the same order, with equal tensors under each."""
    assert a and list(a) == list(b), sorted(set(a) ^ set(b))
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_checkpoint_round_trip_equals(compose, tiny, tmp_path):
    trainer = Trainer(compose([*tiny, "env=fetch_reach"]), tmp_path / "a")
    trainer.train()
    state = load_checkpoint(tmp_path / "a" / "checkpoint.pt")
    other = Trainer(compose([*tiny, "env=fetch_reach", "seed=9"]), tmp_path / "b")
    other.load_state_dict(state)
    assert_same_tensors(trainer.agent.loss.state_dict(), other.agent.loss.state_dict())
    assert any("target" in k for k in trainer.agent.loss.state_dict())
    assert_same_tensors(trainer.agent.normalizer.state_dict(), other.agent.normalizer.state_dict())
    assert len(other.replay) == len(trainer.replay) == 4
    assert (other.replay._storage._storage[:4] == trainer.replay._storage._storage[:4]).all()
    assert (
        other.agent.critic_optim.state_dict()["state"][0]["step"]
        == trainer.agent.critic_optim.state_dict()["state"][0]["step"]
    )
    assert (other.epoch, other.env_steps) == (trainer.epoch, trainer.env_steps)
    # the loaded env streams continue where the saved ones stopped: same next goals
    assert torch.equal(trainer.base_env.reset()["desired_goal"], other.base_env.reset()["desired_goal"])
    assert torch.equal(trainer.base_env.sample_goal_candidates(3), other.base_env.sample_goal_candidates(3))


def _trainer_setting(name: str) -> int:
    return int(next(a for a in LONG_TINY if a.startswith(f"trainer.{name}=")).split("=", 1)[1])


N_CYCLES, N_EPOCHS = _trainer_setting("n_cycles"), _trainer_setting("n_epochs")


def kill9_in_epoch_2(cmd, env, kill_at: int = N_CYCLES + 2, timeout: float = 300) -> int:
    """Start ``cmd`` and SIGKILL it once its progress bar shows ``kill_at`` cycles done (2 into epoch 2).

    The bar (``trainer.progress_bar=true``, redrawn after every cycle) is read from stderr; the
    kill comes from observed progress rather than a sleep. Returns the last cycle count seen.
    """
    env = dict(env, TQDM_MININTERVAL="0", TQDM_MINITERS="1")  # one redraw per cycle
    proc = subprocess.Popen(
        [*cmd, "trainer.progress_bar=true"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    seen, killed, text, deadline = 0, False, "", time.time() + timeout
    try:
        while not killed and time.time() < deadline:
            if not select.select([proc.stderr], [], [], 1.0)[0]:
                continue
            chunk = os.read(proc.stderr.fileno(), 65536)
            if not chunk:
                break  # the run ended before we saw epoch 2 under way
            text = (text + chunk.decode(errors="replace"))[-4000:]
            counts = re.findall(rf"\|\s*(\d+)/{N_EPOCHS * N_CYCLES} \[", text)
            seen = int(counts[-1]) if counts else seen
            if seen >= kill_at:  # by default: epoch 1 is checkpointed and epoch 2 is 2 cycles in
                proc.send_signal(signal.SIGKILL)
                killed = True
    finally:
        if proc.poll() is None and not killed:
            proc.kill()
        proc.wait()
        proc.stderr.close()
    assert killed, f"never saw epoch 2 under way (last cycle count {seen}): {text[-600:]}"
    assert proc.returncode == -signal.SIGKILL, (proc.returncode, text[-600:])  # it had not ended by itself
    return seen


def test_kill9_mid_epoch_then_resume_gives_same_metrics(tmp_path):
    env = dict(os.environ, RL_WARNINGS="0")
    ref_dir = tmp_path / "ref"
    subprocess.run(cli(*LONG_TINY, f"hydra.run.dir={ref_dir}"), check=True, env=env, capture_output=True, timeout=600)
    for attempt in range(3):  # a loaded machine may run past the end of epoch 2 before the kill lands
        run_dir = tmp_path / f"run{attempt}"
        seen = kill9_in_epoch_2(cli(*LONG_TINY, f"hydra.run.dir={run_dir}"), env)
        if (run_dir / "metrics.jsonl").is_file() and len(read_metrics(run_dir)) == 1:
            break
    # the kill landed inside epoch 2: cycles of it had run, its metrics and checkpoint never came
    assert N_CYCLES < seen < 2 * N_CYCLES
    assert [m["epoch"] for m in read_metrics(run_dir)] == [1]
    state = load_checkpoint(run_dir / "checkpoint.pt")
    assert (state["epoch"], state["progress"]["cycle"]) == (1, 0)  # the epoch-1 checkpoint survived, no later one
    assert "resumed at epoch 1" in resume(run_dir, tmp_path / "resume_log", env).stdout
    assert read_metrics(run_dir) == read_metrics(ref_dir)


def test_sigterm_writes_checkpoint_and_resume_finishes(tmp_path):
    env = dict(os.environ, RL_WARNINGS="0")
    run_dir = tmp_path / "run"
    proc = subprocess.Popen(
        cli(*LONG_TINY, f"hydra.run.dir={run_dir}", "trainer.checkpoint_every=0"),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for_first_epoch(run_dir)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err[-2000:]
    assert "resume=" in err
    state = load_checkpoint(run_dir / "checkpoint.pt")
    assert state["epoch"] >= 1
    resume(run_dir, tmp_path / "log", env)
    assert [m["epoch"] for m in read_metrics(run_dir)] == [1, 2, 3]


def test_ctrl_c_with_worker_envs_checkpoints_and_leaves_no_process(tmp_path):
    # Ctrl-C reaches the whole process group: the env workers must leave it to the trainer
    run_dir = tmp_path / "run"
    args = [a for a in LONG_TINY if not a.startswith("env=")] + ["env=fetch_reach", "env.workers=true"]
    proc = subprocess.Popen(
        cli(*args, "trainer.n_epochs=50", f"hydra.run.dir={run_dir}", "trainer.checkpoint_every=0"),
        env=dict(os.environ, RL_WARNINGS="0"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, like a terminal job
    )
    wait_for_first_epoch(run_dir)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err[-2000:]
    assert load_checkpoint(run_dir / "checkpoint.pt")["epoch"] >= 1
    deadline = time.time() + 30  # no worker outlives the run (an exited one may be reaped late)
    while time.time() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        pytest.fail("env worker processes outlived the run")


def test_resume_auto_in_existing_folder(compose, tmp_path):
    env = dict(os.environ, RL_WARNINGS="0")
    args = ["debug=smoke", "env=maze_a", "logger=none", f"hydra.run.dir={tmp_path}", "resume=auto"]
    subprocess.run(cli(*args), check=True, env=env, capture_output=True, timeout=300)
    again = subprocess.run(cli(*args, "trainer.n_epochs=2"), env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "resumed at epoch 1" in again.stdout
    assert [m["epoch"] for m in read_metrics(tmp_path)] == [1, 2]
    # a different run in the same folder is refused in one line, and the folder's run is left alone
    other = subprocess.run(cli(*args, "seed=7"), env=env, capture_output=True, text=True, timeout=300)
    assert other.returncode != 0 and "other settings: seed (saved 0, now 7)" in other.stderr
    assert other.stderr.strip().count("\n") == 0
    assert [m["epoch"] for m in read_metrics(tmp_path)] == [1, 2]
    # ... its .hydra files too (the figures and the stage pages read the run's config from them)
    from omegaconf import OmegaConf

    assert OmegaConf.load(tmp_path / ".hydra" / "config.yaml").seed == 0
    assert "seed=7" not in (tmp_path / ".hydra" / "overrides.yaml").read_text()


def test_fresh_run_refuses_a_folder_holding_a_run(tmp_path):
    """A second start without resume= in a run's folder (or two sweep jobs the subdir does not tell apart)
    would append to its metrics and replace its checkpoint: it is refused in one line, the run left as it was."""
    from omegaconf import OmegaConf

    env = dict(os.environ, RL_WARNINGS="0")
    base = ["debug=smoke", "env=maze_a", "logger=none", "algo.hidden=16"]
    assert subprocess.run(cli(*base, f"hydra.run.dir={tmp_path}"), env=env, capture_output=True).returncode == 0
    logged, saved = (tmp_path / "metrics.jsonl").read_text(), (tmp_path / "checkpoint.pt").read_bytes()
    again = subprocess.run(cli(*base, "seed=7", f"hydra.run.dir={tmp_path}"), env=env, capture_output=True, text=True)
    lines = [line for line in again.stderr.splitlines() if line.strip()]
    assert again.returncode == 2 and len(lines) == 1, again.stderr[-2000:]
    assert "already holds a run" in lines[0] and "resume=auto" in lines[0] and "hydra.run.dir" in lines[0]
    assert (tmp_path / "metrics.jsonl").read_text() == logged
    assert (tmp_path / "checkpoint.pt").read_bytes() == saved
    assert OmegaConf.load(tmp_path / ".hydra" / "config.yaml").seed == 0
    # a start refused by the config check leaves the folder's .hydra files as they were too
    bad = subprocess.run(cli(*base, "seed=9", "+foo=1", f"hydra.run.dir={tmp_path}"), env=env, capture_output=True)
    assert bad.returncode == 2 and OmegaConf.load(tmp_path / ".hydra" / "config.yaml").seed == 0
    assert "foo" not in (tmp_path / ".hydra" / "overrides.yaml").read_text()
    # a sweep over a group the default subdir does not name: the first job runs, the second is refused
    sweep = tmp_path / "sweep"
    out = subprocess.run(
        cli("-m", *base, "algo=ddpg_her,td3_her", f"hydra.sweep.dir={sweep}"), env=env, capture_output=True, text=True
    )
    (job,) = [p.parent for p in sweep.rglob("metrics.jsonl")]
    assert [m["epoch"] for m in read_metrics(job)] == [1]
    assert OmegaConf.load(job / ".hydra" / "config.yaml").algo.name == "ddpg"
    assert out.returncode != 0 and "hydra.sweep.subdir" in out.stderr
    # ... also when both jobs start at once (the parallel launcher): the folder lock refuses the second
    sweep = tmp_path / "parallel"
    jobs = ["hydra/launcher=parallel", "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"]
    out = subprocess.run(cli("-m", *base, "algo=ddpg_her,td3_her", *jobs), env=env, capture_output=True, text=True)
    (job,) = [p.parent for p in sweep.rglob("metrics.jsonl")]
    assert [m["epoch"] for m in read_metrics(job)] == [1], out.stderr[-2000:]
    trained = ckpt.checkpoint_config(load_checkpoint(job / "checkpoint.pt"), job).algo.name
    assert OmegaConf.load(job / ".hydra" / "config.yaml").algo.name == trained  # the record is the run's own


def test_run_lock_is_exclusive_and_released(tmp_path):
    from vds_torchrl.run_folder import RunLock

    first, second = RunLock(tmp_path), RunLock(tmp_path)
    assert first.acquire() and not second.acquire()
    first.release()
    assert second.acquire()
    second.release()


def test_run_lock_goes_on_unlocked_where_the_file_system_has_no_flock(tmp_path, monkeypatch):
    """Some network mounts answer flock with ENOLCK: a run there must train, not be refused as busy."""
    import errno

    from vds_torchrl import run_folder

    def no_flock(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(run_folder.fcntl, "flock", no_flock)
    lock = run_folder.RunLock(tmp_path)
    assert lock.acquire()
    lock.release()


def test_resume_auto_in_a_committed_run_folder_keeps_its_metrics(compose, tmp_path):
    """A fresh checkout holds a sweep's metric files and configs but not its checkpoints (git ignores them)."""
    from omegaconf import OmegaConf

    env = dict(os.environ, RL_WARNINGS="0")
    args = ["debug=smoke", "env=maze_a", "logger=none", f"hydra.run.dir={tmp_path}", "resume=auto"]

    def run(*extra):
        return subprocess.run(cli(*args, *extra), env=env, capture_output=True, text=True, timeout=300)

    assert run("trainer.n_epochs=2").returncode == 0
    (tmp_path / "checkpoint.pt").unlink()
    logged = (tmp_path / "metrics.jsonl").read_text()
    # done: nothing is trained again and the folder's metrics stay as they are
    done = run("trainer.n_epochs=2")
    assert done.returncode == 0 and "nothing left to train" in done.stdout, done.stderr[-2000:]
    assert (tmp_path / "metrics.jsonl").read_text() == logged
    # another run's command in the folder is refused in one line, and the folder keeps its own .hydra files
    other = run("trainer.n_epochs=2", "seed=7")
    assert other.returncode != 0 and "other settings: seed (saved 0, now 7)" in other.stderr
    assert other.stderr.strip().count("\n") == 0
    assert OmegaConf.load(tmp_path / ".hydra" / "config.yaml").seed == 0
    assert (tmp_path / "metrics.jsonl").read_text() == logged
    # not done: it cannot be resumed, so it starts again; the old metrics are set aside, not appended to,
    # and a line cut short by a killed run does not stop the count
    with (tmp_path / "metrics.jsonl").open("a") as f:
        f.write('{"epoch": 3, "env_ste')
    for attempt, stale in ((1, "metrics.stale.jsonl"), (2, "metrics.stale-2.jsonl")):
        more = run("trainer.n_epochs=3")
        assert more.returncode == 0 and "starting it again from epoch 0" in more.stdout, more.stderr[-2000:]
        assert [m["epoch"] for m in read_metrics(tmp_path)] == [1, 2, 3]
        assert (tmp_path / stale).read_text().startswith(logged), attempt
        (tmp_path / "checkpoint.pt").unlink()
        (tmp_path / "metrics.jsonl").write_text(logged)  # as committed after the first attempt


def test_resume_auto_recognises_a_committed_run_of_an_older_version(tmp_path):
    """A committed run's ``.hydra/original`` is read as a checkpoint's config is, old-layout keys translated:
    the early maze runs saved ``trainer.n_cycles: null`` (meaning the env's 10), which today's command of the
    same overrides spells 10; without the translation ``resume=auto`` refused the run's own command."""
    import shutil

    from omegaconf import OmegaConf

    committed = Path(__file__).parents[2] / "docs" / "results" / "maze" / "runs" / "maze_a" / "uniform" / "seed=0"
    run_dir = tmp_path / "run"  # ("=" in a path would need quoting in hydra.run.dir)
    shutil.copytree(committed, run_dir, ignore=shutil.ignore_patterns("figures"))
    original = run_dir / ".hydra" / "original" / "config.yaml"
    assert OmegaConf.load(original).trainer.n_cycles is None  # the old layout this test is about
    overrides = [o for o in OmegaConf.load(original.parent / "overrides.yaml") if not o.startswith("hydra")]
    logged = (run_dir / "metrics.jsonl").read_text()
    env = dict(os.environ, RL_WARNINGS="0")
    done = subprocess.run(
        cli(*overrides, "resume=auto", f"hydra.run.dir={run_dir}"), env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and "nothing left to train" in done.stdout, done.stderr[-2000:]
    assert (run_dir / "metrics.jsonl").read_text() == logged
    assert (run_dir / ".hydra" / "config.yaml").read_text() == original.read_text()


def test_two_resumes_leave_one_row_per_epoch(tmp_path):
    """Each session logs past its checkpoint, then dies; each resume cuts the files back to the checkpoint."""
    from omegaconf import OmegaConf

    from vds_torchrl.config import LoggerConfig
    from vds_torchrl.trainers.metrics import make_metrics_sink, truncate_metric_files

    cfg = OmegaConf.create({"logger": OmegaConf.structured(LoggerConfig(backends=["csv"]))})

    def row(epoch):
        return {"epoch": epoch, "env_steps": 100 * epoch, "eval/success_rate": epoch / 10, "train/loss": float("nan")}

    checkpoint = None  # (epoch, env_steps) of the last checkpoint
    for logged, checkpointed in (([1, 2], 1), ([2, 3], 2), ([3], 3)):
        if checkpoint is not None:
            truncate_metric_files(tmp_path, *checkpoint)
        sink = make_metrics_sink(cfg, tmp_path)
        for epoch in logged:
            sink.log(row(epoch))
            sink.log_image("goal_space", tmp_path / "figures" / f"goal_space_{epoch}.png", step=100 * epoch)
        sink.close()
        checkpoint = (checkpointed, 100 * checkpointed)
    assert [json.loads(line)["epoch"] for line in (tmp_path / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    scalars = tmp_path / "csv" / "scalars"
    assert (scalars / "epoch.csv").read_text() == "100,1.0\n200,2.0\n300,3.0\n"
    assert (scalars / "eval" / "success_rate.csv").read_text() == "100,0.1\n200,0.2\n300,0.3\n"
    assert [line.split(",")[0] for line in (scalars / "train" / "loss.csv").read_text().splitlines()] == [
        "100",
        "200",
        "300",
    ]
    images = (tmp_path / "csv" / "images" / "goal_space.csv").read_text().splitlines()
    assert images == [f"{100 * e},figures/goal_space_{e}.png" for e in (1, 2, 3)]
    assert not list(tmp_path.rglob("*.tmp"))


class _Payload:
    def __reduce__(self):
        return (print, ("this would run arbitrary code",))


def test_pickled_code_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": ckpt.FORMAT, "loss": _Payload()}, path)
    with pytest.raises(CheckpointError, match="evil.pt: refused, the file carries pickled code"):
        load_checkpoint(path)


class _Shell:
    def __reduce__(self):
        return (os.system, ("echo this would run a shell command",))


@pytest.mark.parametrize("content", [bytes(range(256)) * 20, b"hello", b"junk bytes\n"], ids=["bytes", "hello", "text"])
def test_random_bytes_are_a_damaged_file_not_pickled_code(tmp_path, content):
    """Junk fails the weights-only unpickler too (or reads as opcodes of a missing memo), but it is no code
    to refuse: say the file is damaged, in one line."""
    junk = tmp_path / "junk.pt"
    junk.write_bytes(content)
    with pytest.raises(CheckpointError, match="junk.pt: truncated or not a torch checkpoint"):
        load_checkpoint(junk)


def test_a_blocked_module_is_refused_as_pickled_code(tmp_path):
    """torch words the refusal of a blocked module (posix.system) differently from an unknown global."""
    path = tmp_path / "shell.pt"
    torch.save({"format": ckpt.FORMAT, "loss": _Shell()}, path)
    with pytest.raises(CheckpointError, match="shell.pt: refused, the file carries pickled code"):
        load_checkpoint(path)


def test_truncated_and_foreign_files(compose, tiny, tmp_path):
    Trainer(compose([*tiny, "env=maze_a"]), tmp_path).train()
    good = (tmp_path / "checkpoint.pt").read_bytes()
    broken = tmp_path / "broken.pt"
    broken.write_bytes(good[: len(good) // 2])
    with pytest.raises(CheckpointError, match="broken.pt: truncated or not a torch checkpoint"):
        load_checkpoint(broken)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(CheckpointError, match="foreign.pt: not a vds_torchrl checkpoint"):
        load_checkpoint(foreign)
    out = subprocess.run(
        cli(f"resume={broken}", f"hydra.run.dir={tmp_path / 'x'}"),
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, RL_WARNINGS="0"),
    )
    assert out.returncode == 2
    error_lines = [line for line in out.stderr.splitlines() if "error:" in line]
    assert len(error_lines) == 1 and "broken.pt" in error_lines[0]
    with pytest.raises(CheckpointError, match="no checkpoint there"):
        ckpt.resolve_checkpoint(tmp_path / "missing")


def test_nan_stops_run_and_keeps_last_checkpoint(compose, tmp_path):
    trainer = Trainer(
        compose(
            [
                "env=maze_a",
                "logger=none",
                "algo.hidden=32",
                "algo.n_batches=2",
                "algo.batch_size=32",
                "trainer.n_cycles=2",
                "trainer.n_epochs=3",
                "trainer.n_test_rollouts=1",
                "trainer.progress_bar=false",
            ]
        ),
        tmp_path,
    )
    real_update = trainer.agent.update

    def poisoned(batch):
        out = real_update(batch)
        if trainer.epoch >= 1:
            out["loss_critic"] = torch.tensor(float("nan"))
        return out

    trainer.agent.update = poisoned
    with pytest.raises(NonFiniteError, match=r"non-finite loss_critic \(nan\) at epoch 2, cycle 1"):
        trainer.train()
    assert load_checkpoint(tmp_path / "checkpoint.pt")["epoch"] == 1


def test_disk_full_keeps_previous_checkpoint(compose, tiny, tmp_path, monkeypatch):
    trainer = Trainer(compose([*tiny, "env=maze_a"]), tmp_path)
    trainer.train()
    before = (tmp_path / "checkpoint.pt").read_bytes()

    def full_disk(obj, f, *a, **kw):
        f.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ckpt.torch, "save", full_disk)
    with pytest.raises(OSError, match="No space left"):
        trainer.save_checkpoint()
    assert (tmp_path / "checkpoint.pt").read_bytes() == before
    assert not list(tmp_path.glob("*.tmp"))


def test_replay_over_budget_is_memory_mapped_and_its_run_resumes_exactly(compose, tiny, tmp_path, without_timings):
    # its checkpoint must hold plain tensors: weights_only loads refuse MemoryMappedTensor
    from torchrl.data import LazyMemmapStorage

    cfg = compose([*tiny, "env=maze_a", "algo.replay_memory_budget_gb=0.0001", "trainer.n_epochs=2"])
    reference = Trainer(cfg, tmp_path / "ref")
    assert isinstance(reference.replay._storage, LazyMemmapStorage)
    expected = without_timings(reference.train())
    assert (tmp_path / "ref" / "replay_memmap").exists()
    first = Trainer(cfg, tmp_path / "run")
    first.run_cycle(first.progress)  # one cycle of epoch 1, then a checkpoint ...
    first.save_checkpoint()
    resumed = Trainer(cfg, tmp_path / "run")
    resumed.resume_from(tmp_path / "run")  # ... that a fresh trainer loads and continues
    assert without_timings(resumed.train()) == expected


def test_resume_continues_the_same_wandb_run(compose, tiny, tmp_path):
    overrides = [*tiny, "env=maze_a", "logger=wandb", "logger.mode=offline"]
    first = Trainer(compose(overrides), tmp_path)
    first.train()
    run_id = first.wandb_run_id
    assert run_id and load_checkpoint(tmp_path / "checkpoint.pt")["wandb_run_id"] == run_id
    again = Trainer(compose([*overrides, "trainer.n_epochs=2"]), tmp_path)
    again.resume_from(tmp_path)
    again.train()
    assert again.wandb_run_id == run_id
    # each session leaves an offline folder named after the run id (wandb appends "-1" when
    # both sessions start within the same second): both carry the same id
    folders = sorted(p.name for p in tmp_path.rglob("offline-run-*") if p.is_dir())
    pattern = re.compile(rf"offline-run-\d{{8}}_\d{{6}}-{run_id}(-\d+)?")
    assert len(folders) == 2 and all(pattern.fullmatch(name) for name in folders), folders


def test_resume_extends_a_finished_run_and_refuses_other_changes(tmp_path):
    """``resume=<run> trainer.n_epochs=<more>`` extends a run; changing what it learns fails in one line."""
    run_dir, env = tmp_path / "run", {**os.environ, "RL_WARNINGS": "0"}
    base = ["debug=smoke", "logger=none", "algo.hidden=16", "env=maze_a", f"hydra.run.dir={run_dir}"]
    assert subprocess.run(cli(*base), env=env, capture_output=True, timeout=300).returncode == 0
    again = [f"resume={run_dir}", f"hydra.run.dir={tmp_path / 'log'}"]
    done = subprocess.run(cli(*again), env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "nothing left to train" in done.stdout and "trainer.n_epochs" in done.stdout
    longer = subprocess.run(cli(*again, "trainer.n_epochs=2"), env=env, capture_output=True, text=True, timeout=300)
    assert longer.returncode == 0, longer.stderr[-2000:]
    assert [m["epoch"] for m in read_metrics(run_dir)] == [1, 2]
    shorter = subprocess.run(cli(*again, "trainer.n_epochs=1"), env=env, capture_output=True, text=True, timeout=300)
    assert "has done 2 epochs, trainer.n_epochs is 1" in shorter.stdout, shorter.stdout[-2000:]
    changed = subprocess.run(cli(*again, "algo.lr_actor=0.5"), env=env, capture_output=True, text=True, timeout=300)
    assert changed.returncode == 2 and "Traceback" not in changed.stderr
    lines = [line for line in changed.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "algo.lr_actor" in lines[0] and "start a new run" in lines[0]
    assert [m["epoch"] for m in read_metrics(run_dir)] == [1, 2]  # the refused resume touched nothing


def test_every_reader_of_metrics_jsonl_skips_the_lines_a_killed_run_leaves(tmp_path):
    """One tolerant reader behind all of them: a cut-short line, a blank one, a row that is not an object
    (``3``, ``[1]``) and one without a numeric epoch are skipped by the epoch count, the curves, the compute sum and the resume cut."""
    from vds_torchrl.reproduce import cpu_hours
    from vds_torchrl.trainers.metrics import truncate_metric_files
    from vds_torchrl.viz.results import read_curve

    rows = [{"epoch": e, "env_steps": 1000 * e, "eval/success_rate": e / 10, "time/epoch_s": 1800.0} for e in (1, 2, 3)]
    good = [json.dumps(r) for r in rows]
    path = tmp_path / "run" / "metrics.jsonl"
    path.parent.mkdir()
    path.write_text(
        "\n".join([good[0], "3", "", "[1]", good[1], '{"epoch": null}', good[2], '{"epoch": 4, "env_ste']) + "\n"
    )
    assert ckpt.logged_epochs(path.parent) == 3
    steps, values = read_curve(path, "env_steps", "eval/success_rate")
    assert steps.tolist() == [1000, 2000, 3000] and values.tolist() == [0.1, 0.2, 0.3]
    assert cpu_hours(tmp_path) == 1.5
    truncate_metric_files(path.parent, epoch=2, env_steps=2000)
    assert path.read_text().splitlines() == good[:2]


def test_rng_state_carries_the_cuda_generators_once_cuda_is_in_use(monkeypatch):
    # on CUDA the exploration noise and replay draws come from the device generators: without
    # their state a resumed GPU run would not continue the interrupted one
    fake = [torch.tensor([1, 2, 3], dtype=torch.uint8), torch.tensor([4, 5], dtype=torch.uint8)]
    restored = []
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_initialized", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "get_rng_state_all", lambda: fake)
    monkeypatch.setattr(torch.cuda, "set_rng_state_all", restored.extend)
    state = ckpt.rng_state()
    assert [t.tolist() for t in state["cuda"]] == [[1, 2, 3], [4, 5]]
    ckpt.set_rng_state(state)
    assert restored == fake
    # a checkpoint from a machine with another GPU count (or none) leaves the generators alone
    restored.clear()
    ckpt.set_rng_state({**state, "cuda": fake[:1]})
    ckpt.set_rng_state({key: value for key, value in state.items() if key != "cuda"})
    assert restored == []

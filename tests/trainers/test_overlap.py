"""``trainer.overlap=true``: episodes stepped in a collector process one cycle ahead (policy lag 1).

What must hold: the episodes have the layout (and, for the same weights and streams, the
contents) of the sequential collector's; cycle ``c``'s episodes act with the weights of the end
of cycle ``c - 2``; the curriculum still chooses the goals (VDS's proposal reaches the worker's
simulators); same seed, same run; a checkpoint with episodes in flight resumes exactly.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.errors import ConfigError
from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.callbacks import Callback
from vds_torchrl.trainers.overlap import CollectorProcessError

# no exploration noise: an episode's actions are its policy's, so the weights that acted can be told
NO_NOISE = ["algo.exploration.random_eps=0", "algo.exploration.noise_eps=0"]


class Recorder(Callback):
    """The stored episodes of every cycle and the explore policy's weights at the end of every cycle."""

    def __init__(self, trainer: Trainer) -> None:
        self.rollouts, self.weights = [], [_policy_weights(trainer)]
        store = trainer.store

        def recording_store(rollout):
            self.rollouts.append(rollout.clone())
            return store(rollout)

        trainer.store = recording_store

    def on_cycle_end(self, trainer) -> None:
        self.weights.append(_policy_weights(trainer))


def _trainer(compose, overrides, run_dir, overlap: bool = True) -> Trainer:
    return Trainer(compose([*overrides, "logger=none", f"trainer.overlap={overlap}"]), run_dir, callbacks=[])


def _policy_weights(trainer: Trainer) -> dict:
    return {k: v.clone() for k, v in trainer.agent.explore_policy.state_dict().items()}


def _recorded_run(compose, overrides, run_dir) -> tuple[Trainer, Recorder]:
    """An overlap run trained to its end with a :class:`Recorder` as its only callback."""
    t = _trainer(compose, overrides, run_dir)
    recorder = Recorder(t)
    t.callbacks = [recorder]
    t.train()
    return t, recorder


def _actions(trainer: Trainer, weights: dict, rollout) -> torch.Tensor:
    """What the explore policy with ``weights`` does on ``rollout``'s observations (no noise: deterministic)."""
    policy = trainer.agent.explore_policy
    policy.load_state_dict(weights)
    return policy(rollout.select("observation", "desired_goal").clone()).get("action")


def test_first_episodes_equal_the_sequential_collectors(compose, tiny, tmp_path):
    """Same weights and env streams: the worker's first episodes are the sequential collector's, key by key."""
    overrides = [*tiny, *NO_NOISE, "env=fetch_reach", "seed=3"]
    batches = {}
    for overlap in (False, True):
        t = _trainer(compose, overrides, tmp_path / str(overlap), overlap)
        batches[overlap] = t.collect()
        t.close()
    ours, ref = batches[True], batches[False]
    assert ours.batch_size == ref.batch_size
    assert set(ours.keys(True, True)) == set(ref.keys(True, True))
    for key in ref.keys(True, True):
        assert torch.equal(ours.get(key), ref.get(key)), key


def test_episodes_act_with_the_weights_of_two_cycles_before(compose, tiny, tmp_path):
    """Cycle c (0-based) is stepped during cycle c - 1's updates with the weights of the end of cycle c - 2."""
    overrides = [*tiny, *NO_NOISE, "env=fetch_reach", "trainer.n_cycles=4", "algo.lr_actor=0.05"]
    t, recorder = _recorded_run(compose, overrides, tmp_path)
    for c in range(2, 4):
        rollout, acted = recorder.rollouts[c], recorder.rollouts[c].get("action")
        assert torch.allclose(acted, _actions(t, recorder.weights[c - 1], rollout), atol=1e-6)  # after cycle c - 2
        assert not torch.allclose(acted, _actions(t, recorder.weights[c], rollout), atol=1e-3)  # not after c - 1
    t.close()


def test_same_seed_same_run_and_resume_with_episodes_in_flight(compose, tiny, tmp_path):
    """VDS on MazeA: two runs agree bit for bit, and one stopped after epoch 1 (a rollout in flight) then
    resumed in a new trainer (a new collector process) ends where the uninterrupted run ends."""
    overrides = [*tiny, "env=maze_a", "curriculum=vds_light", "trainer.n_epochs=2", "trainer.n_cycles=3"]
    finals = []
    for name in ("a", "b"):
        t = _trainer(compose, overrides, tmp_path / name)
        history = t.train()
        finals.append((_policy_weights(t), [m["eval/success_rate"] for m in history], t.curriculum.state_dict()))
        t.close()
    first = _trainer(compose, overrides, tmp_path / "c")
    first.train(epochs=1)
    path = first.save_checkpoint()
    assert first.state_dict()["collector"]["pending_rollout"] is not None
    first.close()
    second = _trainer(compose, overrides, tmp_path / "c")
    second.resume_from(path)
    second.train()
    resumed = _policy_weights(second)
    second.close()
    for reference in (finals[1][0], resumed):
        assert reference.keys() == finals[0][0].keys()
        for key, value in finals[0][0].items():
            assert torch.equal(value, reference[key]), key
    assert finals[0][1] == finals[1][1]


@pytest.mark.parametrize("curriculum", CURRICULA.names())
def test_every_curriculum_runs_with_overlap(compose, tiny, tmp_path, curriculum):
    """Goals are chosen in the main process for the worker's simulators; they are the episodes' goals."""
    t = _trainer(compose, [*tiny, "env=maze_a", f"curriculum={curriculum}"], tmp_path)
    recorder = Recorder(t)
    t.callbacks = [recorder]
    history = t.train()
    assert history[-1]["env_steps"] == t.n_cycles * t.T * t.cfg.env.num_envs
    recent = getattr(t.curriculum, "recent_goals", None)
    if recent is not None:  # the last goals chosen (those of the episodes in flight) are the worker's
        pending = t.collector._receive()
        assert torch.equal(pending.get("desired_goal")[:, 0], recent[-t.cfg.env.num_envs :])
    t.close()


def test_overlap_with_env_workers_is_refused_in_one_line(compose, tmp_path):
    with pytest.raises(ConfigError, match=r"env.workers=true: set env.workers=false with trainer.overlap=true"):
        _trainer(compose, ["env=fetch_reach", "env.workers=true"], tmp_path)


def test_a_dead_collector_process_is_a_one_line_error(compose, tiny, tmp_path):
    t = _trainer(compose, [*tiny, "env=maze_a"], tmp_path)
    t.collector.process._process.kill()
    t.collector.process._process.join()
    with pytest.raises(CollectorProcessError, match="collector process of trainer.overlap=true died"):
        t.collect()
    t.close()


def _train_then_die(run_dir, conn) -> None:
    import os
    import signal

    from vds_torchrl.config import compose_config

    cfg = compose_config(["debug=smoke", "env=maze_a", "logger=none", "trainer.overlap=true"])
    t = Trainer(cfg, run_dir, callbacks=[])
    conn.send(t.collector.process._process.pid)
    os.kill(os.getpid(), signal.SIGKILL)


def test_the_collector_process_exits_when_training_is_killed(tmp_path):
    """kill -9 of the training process leaves no collector process behind (it would hold memory forever)."""
    import multiprocessing
    import os
    import signal
    import time

    context = multiprocessing.get_context("fork")  # the training process: a fork of this one
    ours, theirs = context.Pipe()
    training = context.Process(target=_train_then_die, args=(str(tmp_path), theirs))
    training.start()
    assert ours.poll(120), "the training process did not start its collector process"
    worker = ours.recv()
    training.join(30)
    assert training.exitcode == -signal.SIGKILL
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            status = Path(f"/proc/{worker}/status").read_text()
        except (FileNotFoundError, ProcessLookupError):
            return
        if "\nState:\tZ" in status:  # exited; waiting for an init that does not reap
            return
        time.sleep(0.2)
    os.kill(worker, signal.SIGKILL)
    raise AssertionError(f"collector process {worker} outlived the killed training process")


def test_an_unclosed_trainer_does_not_hang_the_exit(tmp_path):
    """A run that fails before ``close()`` (e.g. a refused checkpoint: ``sys.exit``) exits at once.

    multiprocessing's exit handler would wait forever on a worker that ignores SIGTERM.
    """
    import subprocess
    import sys

    script = (
        "from vds_torchrl.config import compose_config\n"
        "from vds_torchrl.trainers import Trainer\n"
        "if __name__ == '__main__':\n"
        "    cfg = compose_config(['debug=smoke', 'env=maze_a', 'logger=none', 'trainer.overlap=true'])\n"
        f"    t = Trainer(cfg, {str(tmp_path)!r}, callbacks=[])\n"
        "    t.collect()\n"
        "    raise SystemExit(3)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 3, out.stderr[-2000:]


def test_random_actions_of_the_first_steps_reach_the_worker(compose, tiny, tmp_path):
    """``algo.random_steps``: the worker's episodes take uniform random actions exactly while the trainer says so."""
    overrides = [*tiny, *NO_NOISE, "env=maze_a", "trainer.n_cycles=3", "algo.random_steps=100"]
    t, recorder = _recorded_run(compose, overrides, tmp_path)
    assert t.cfg.env.num_envs * t.T == 100  # so cycle 0 alone is random
    for c, weights in ((0, recorder.weights[0]), (1, recorder.weights[0]), (2, recorder.weights[1])):
        rollout = recorder.rollouts[c]
        assert torch.allclose(rollout.get("action"), _actions(t, weights, rollout), atol=1e-6) == (c > 0), c
    t.close()


def test_a_checkpoint_loads_with_or_without_overlap(compose, tiny, tmp_path):
    """The env streams keep the layout of a run without overlap, so vds-eval needs no collector process;
    a checkpoint of the layout before 2026-12-22 (noise stream inside rng.train_env) still resumes."""
    from vds_torchrl.trainers.evaluate import evaluate_checkpoint, load_trainer

    overrides = [*tiny, "env=maze_a", "trainer.n_epochs=1"]
    t = _trainer(compose, overrides, tmp_path / "overlap")
    t.train()
    state = t.state_dict()
    path = t.save_checkpoint()
    t.close()
    plain = _trainer(compose, overrides, tmp_path / "plain", overlap=False)
    assert state["rng"]["train_env"].keys() == plain.base_env.rng_state().keys()
    plain.load_state_dict(state)  # without overlap: the episodes in flight are dropped, nothing else differs
    assert torch.equal(plain.base_env._generator.get_state(), state["rng"]["train_env"]["goals"])
    plain.close()
    loaded = load_trainer(path, tmp_path / "scratch")
    assert loaded.collector.__class__.__name__ == "EpisodeCollector"  # no worker was started
    loaded.close()
    assert 0.0 <= evaluate_checkpoint(path, episodes=4)["eval/success_rate"] <= 1.0

    legacy = dict(
        state, rng={**state["rng"], "train_env": {"env": state["rng"]["train_env"], "torch": torch.get_rng_state()}}
    )
    legacy["collector"] = {"pending_rollout": state["collector"]["pending_rollout"]}
    resumed = _trainer(compose, overrides, tmp_path / "legacy")
    resumed.load_state_dict(legacy)
    assert resumed.collector.process.call("get_torch_rng").equal(legacy["rng"]["train_env"]["torch"])
    resumed.close()


def test_the_proxy_env_answers_static_attributes_and_refuses_live_ones(compose, tiny, tmp_path):
    """The local copy never steps: its position or simulators would be stale, so they are refused in one line."""
    t = _trainer(compose, [*tiny, "env=maze_a"], tmp_path)
    env = t.base_env
    assert env.max_episode_steps == t.T and env.family is env.local.family
    with pytest.raises(AttributeError, match="static attributes only") as err:
        env.position  # noqa: B018 - the attribute access is the test
    assert "\n" not in str(err.value)
    t.close()


@pytest.mark.parametrize("env", ["maze_a", "fetch_reach"])
def test_goal_space_figures_are_drawn_with_overlap(compose, tiny, tmp_path, env):
    """The task is told from the proxy's local copy: mazes get their figure and frontier report, Fetch its figure."""
    from vds_torchrl.viz.heatmaps import render_goal_figures

    t = _trainer(compose, [*tiny, f"env={env}", "curriculum=vds_light"], tmp_path)
    t.train()
    written = render_goal_figures(t, tmp_path / "figures", t.epoch, grid=9, frontier=True)
    t.close()
    names = sorted(p.name for p in written)
    assert names[-1].startswith("goal_space_epoch") and all(p.is_file() for p in written)
    assert any(n.startswith("frontier_epoch") for n in names) == (env == "maze_a")

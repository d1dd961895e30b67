"""End-to-end: the CLI smoke run, the metric files, and a short learning check."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from vds_torchrl.trainers import Trainer

REQUIRED_METRICS = {
    "epoch",
    "env_steps",
    "eval/success_rate",
    "eval/success_at_start",
    "train/success_rate",
    "train/loss_actor",
    "train/loss_critic",
    "time/epoch_s",
    "time/env_steps_per_s",
}


def test_cli_smoke_run(tmp_path):
    run_dir = tmp_path / "run"
    env = dict(os.environ, RL_WARNINGS="0")
    out = subprocess.run(
        [sys.executable, "-m", "vds_torchrl.cli", "debug=smoke", "logger=csv", f"hydra.run.dir={run_dir}"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"run folder {run_dir}" in out.stdout
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 1
    metrics = json.loads(lines[0])
    assert REQUIRED_METRICS <= set(metrics)
    assert metrics["env_steps"] == 2 * 2 * 50  # 2 cycles x 2 envs x T
    assert (run_dir / "csv" / "scalars" / "eval" / "success_rate.csv").exists()  # torchrl CSVLogger
    assert (run_dir / ".hydra" / "config.yaml").exists()
    assert (run_dir / "checkpoint.pt").exists()
    torch.load(run_dir / "checkpoint.pt", weights_only=True)


def test_cli_bad_override_one_line(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "vds_torchrl.cli", "algo.batch_sise=3", f"hydra.run.dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0
    assert "batch_sise" in out.stderr


def test_same_seed_same_metrics(compose, tiny, tmp_path):
    runs = [Trainer(compose([*tiny, "env=maze_a", "seed=3"]), tmp_path / str(i)).train()[0] for i in range(2)]
    strip = [{k: v for k, v in r.items() if not k.startswith("time/")} for r in runs]
    assert strip[0] == strip[1]


def test_success_at_start_is_what_a_still_policy_scores(compose, tiny, tmp_path):
    """FetchPush with zero actions: the object never moves, so last-step success equals the share
    of eval goals already met at reset (~0.09 of them), the floor any learnt policy must beat."""
    from tensordict.nn import TensorDictModule

    trainer = Trainer(compose([*tiny, "env=fetch_push", "trainer.n_test_rollouts=30", "seed=0"]), tmp_path)
    act_dim, keys = trainer.base_env.action_dim, trainer.keys
    trainer.agent.policy = TensorDictModule(
        lambda obs: torch.zeros(*obs.shape[:-1], act_dim), in_keys=[keys.observation], out_keys=[keys.action]
    )
    success, at_start = trainer.evaluate()
    assert 0.0 < at_start < 0.3 and success == at_start, (success, at_start)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fetch_reach_learns(fetch_reach_default_run, seed):
    """Every seed: the default ``vds-train`` run (FetchReach, 5 epochs of 10 cycles, Baselines schedule)
    ends with a policy that meets >= 0.9 of 100 evaluation goals.

    Measured (100 episodes after each epoch, 1 thread; before the env seed-chain change), seeds 0-3: 0.76 0.82 0.98 0.96 1.00 /
    0.91 0.79 0.91 0.99 1.00 / 0.67 0.92 1.00 0.99 1.00 / 0.65 0.83 0.98 1.00 1.00. Two epochs are
    not enough for every seed (0.79-0.92), three are (0.91-1.00); the learner is robust at the default
    budget, so that is what is checked, for every seed rather than a chosen one.
    """
    success, history = fetch_reach_default_run([f"seed={seed}"])
    assert success >= 0.9, (success, [h["eval/success_rate"] for h in history])


def test_maze_a_learns_the_goals_near_the_start(compose, tmp_path):
    """HER on MazeA (3 x 64 nets): after 2 epochs (2000 steps) the goals within 0.45 of the start
    are reached at the last step far more often than by the untrained policy.

    Measured (1 thread): untrained 0.08 for seeds 0-2; after 2 epochs 0.88, 0.71, 0.92.
    """
    from vds_torchrl.viz.heatmaps import policy_success

    cfg = compose(
        ["env=maze_a", "logger=none", "algo.hidden=64", "trainer.n_epochs=2", "trainer.n_test_rollouts=1"]
        + ["trainer.progress_bar=false", "seed=0"]
    )
    trainer = Trainer(cfg, tmp_path)
    trainer.base_env.reset()
    goals = trainer.base_env.sample_goal_candidates(4000)[0]  # the maze's own goal distribution
    near = goals[(goals - trainer.base_env.start.cpu()).norm(dim=-1) < 0.45][:200]
    untrained = policy_success(trainer, near).float().mean().item()
    trainer.train()
    learned = policy_success(trainer, near).float().mean().item()
    assert untrained < 0.2 and learned >= 0.5, (untrained, learned)

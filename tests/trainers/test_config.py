"""Config composition and start-up validation."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from vds_torchrl.cli import config_dir
from vds_torchrl.envs.factory import SUPPORTED_IDS
from vds_torchrl.trainers.trainer import ConfigError, Trainer, relabel_probability, resolve_device

ENV_CHOICES = sorted(p.stem for p in (Path(config_dir()) / "env").glob("*.yaml"))
REQUIRED = {
    "fetch_reach",
    "fetch_push",
    "fetch_pick_and_place",
    "fetch_slide",
    "hand_reach",
    "hand_manipulate_block",
    "hand_manipulate_block_rotate_parallel",
    "hand_manipulate_block_rotate_xyz",
    "hand_manipulate_block_rotate_z",
    "hand_manipulate_egg",
    "hand_manipulate_egg_rotate",
    "hand_manipulate_pen",
    "hand_manipulate_pen_rotate",
    "maze_a",
    "maze_b",
    "maze_c",
}


def test_all_env_choices_exist():
    assert REQUIRED <= set(ENV_CHOICES)


@pytest.mark.parametrize("env", ENV_CHOICES)
def test_every_env_choice_composes(compose, env):
    cfg = compose([f"env={env}"])
    assert cfg.env.name == env and cfg.env.id in SUPPORTED_IDS
    assert cfg.algo.polyak == 0.95 and cfg.algo.batch_size == 256 and cfg.algo.n_batches == 40
    assert cfg.env.max_episode_steps == (100 if env.startswith("hand_manipulate") else 50)


def test_paper_defaults(compose):
    cfg = compose([])
    a = cfg.algo
    assert (a.hidden, a.layers, a.lr_actor, a.lr_critic, a.buffer_size) == (256, 3, 1e-3, 1e-3, 1_000_000)
    assert (a.action_l2, a.clip_return, a.her.replay_k) == (1.0, True, 4)
    assert (a.exploration.random_eps, a.exploration.noise_eps) == (0.3, 0.2)
    assert (a.normalizer.eps, a.normalizer.clip, a.normalizer.clip_obs) == (0.01, 5.0, 200.0)
    assert cfg.env.n_cycles == 10 and cfg.env.num_envs == 2 and cfg.trainer.n_test_rollouts == 10
    assert relabel_probability(a.her) == pytest.approx(0.8)


@pytest.mark.parametrize(
    "override", ["algo.batchsize=3", "algo.batch_size=abc", "env=fetch_reech", "trainer.n_epochs=1.5", "curriculum=foo"]
)
def test_bad_overrides_fail_at_start(compose, override):
    with pytest.raises((HydraException, OmegaConfBaseException)):
        compose([override])


def test_semantic_errors(compose, tmp_path):
    with pytest.raises(ConfigError, match="unknown env id 'FetchFoo-v1'"):
        Trainer(compose(["debug=smoke", "env.id=FetchFoo-v1"]), tmp_path)
    with pytest.raises(ConfigError, match="relabel probability 1.5 is outside"):
        Trainer(compose(["debug=smoke", "algo.her.relabel_probability=1.5"]), tmp_path)
    with pytest.raises(ConfigError, match="exceeds algo.buffer_size"):
        Trainer(compose(["debug=smoke", "algo.batch_size=20000"]), tmp_path)
    with pytest.raises(ConfigError, match="set env.workers=false for the mazes"):
        Trainer(compose(["debug=smoke", "env=maze_a", "env.workers=true"]), tmp_path)


def test_device_choice():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")
    import torch

    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="device=cuda but CUDA is not available"):
            resolve_device("cuda")

"""Helpers of the sweep/launcher/wandb/plot tests: console scripts, subprocess env, Hydra composition.

A plain module (imported as ``exp_helpers``; pytest puts this folder on ``sys.path``), not a
conftest, so that its names can be imported without clashing with ``tests/conftest.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from vds_torchrl.cli import config_dir

BIN = Path(sys.executable).parent

# a run of a few seconds: tiny networks, T = 10, no checkpoint per epoch
FAST = ["debug=smoke", "algo.hidden=32", "env.max_episode_steps=10", "trainer.checkpoint_every=0"]


def script(name: str) -> list[str]:
    """An installed console script of the package (``pyproject.toml [project.scripts]``), next to the interpreter."""
    path = BIN / name
    assert path.is_file(), f"{path} missing: the package is not installed (pip install -e '.[cpu,dev]')"
    return [str(path)]


def vds_train() -> list[str]:
    return script("vds-train")


def vds_plot() -> list[str]:
    return script("vds-plot")


def offline_env(tmp_path: Path, **extra: str) -> dict[str, str]:
    """Subprocess environment that keeps wandb away from the network and from the user's files."""
    home = tmp_path / "home"
    home.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        RL_WARNINGS="0",
        HOME=str(home),
        WANDB_CONFIG_DIR=str(home / "wandb_config"),
        WANDB_CACHE_DIR=str(home / "wandb_cache"),
        WANDB_DATA_DIR=str(home / "wandb_data"),
        WANDB_SILENT="true",
        WANDB_BASE_URL="http://127.0.0.1:9",  # a closed loopback port: never the internet
        WANDB_INIT_TIMEOUT="20",
    )
    for key in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_PROJECT", "WANDB_ENTITY", "WANDB_RUN_GROUP"):
        env.pop(key, None)
    env.update(extra)
    return env


def run(
    cmd: list[str], env: dict[str, str], timeout: int = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """Run a command, capturing text output; ``cwd`` keeps stray ``outputs/`` folders out of the repo."""
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=cwd)


def compose_hydra(overrides):
    """The full config including ``hydra:``, as ``vds-train ... --cfg all`` composes it."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=True)

"""Helpers of the sweep/launcher/wandb/plot tests: console scripts, subprocess env, VDS presence.

A plain module (imported as ``exp_helpers``; pytest puts this folder on ``sys.path``), not a
conftest, so that its names can be imported without clashing with ``tests/conftest.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import vds_torchrl
from vds_torchrl.cli import config_dir

BIN = Path(sys.executable).parent

# a run of a few seconds: tiny networks, T = 10, no checkpoint per epoch
FAST = ["debug=smoke", "algo.hidden=32", "env.max_episode_steps=10", "trainer.checkpoint_every=0"]


def vds_available() -> bool:
    """curriculum=vds is usable: its config group option and its module both exist."""
    # file checks, not an import: importing the curriculum package would pull torch into every caller
    module = Path(vds_torchrl.__file__).parent / "curriculum" / "vds.py"
    return (Path(config_dir()) / "curriculum" / "vds.yaml").is_file() and module.is_file()


def command(script: str, module: str) -> list[str]:
    """The installed console script, else ``python -m module`` (e.g. before pyproject declares it)."""
    path = BIN / script
    return [str(path)] if path.is_file() else [sys.executable, "-m", module]


def vds_train() -> list[str]:
    return command("vds-train", "vds_torchrl.cli")


def vds_plot() -> list[str]:
    return command("vds-plot", "vds_torchrl.viz.plot_results")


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

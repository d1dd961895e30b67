"""wandb conventions, offline runs and failing wandb; nothing here reaches the network.

The subprocess runs point ``WANDB_BASE_URL`` at a closed loopback port and have no API key,
so an online attempt fails at once (no key) and falls back to an offline run.
"""

from __future__ import annotations

import json
import logging
import os

import pytest
from exp_helpers import FAST, offline_env, run, vds_train
from omegaconf import OmegaConf

from vds_torchrl.trainers.metrics import MetricsWriter, wandb_conventions

pytest.importorskip("wandb")


def one_run(tmp_path, *overrides, **env_extra):
    run_dir = tmp_path / "run"
    out = run(
        [*vds_train(), "env=maze_a", *FAST, "logger=wandb", *overrides, f"hydra.run.dir={run_dir}"],
        offline_env(tmp_path, **env_extra),
        timeout=300,
        cwd=tmp_path,
    )
    return run_dir, out


def test_offline_run_keeps_the_resolved_config(tmp_path):
    run_dir, out = one_run(tmp_path, "seed=7", "logger.tags=[smoke]")
    assert out.returncode == 0, out.stderr[-3000:]
    assert len((run_dir / "metrics.jsonl").read_text().splitlines()) == 1 and (run_dir / "metrics.csv").is_file()
    offline = list((run_dir / "wandb").glob("offline-run-*"))
    assert len(offline) == 1 and list(offline[0].glob("run-*.wandb"))
    cfg = OmegaConf.load(offline[0] / "files" / "resolved_config.yaml")
    assert cfg.env.name == "maze_a" and cfg.seed == 7 and cfg.logger.mode == "offline"
    assert "${" not in OmegaConf.to_yaml(cfg)  # fully resolved
    assert "seed=7" in cfg.hydra.overrides and cfg.hydra.output_dir == str(run_dir)  # the Hydra context rides along
    assert f"wandb sync {offline[0]}" in out.stdout  # how to upload it


def test_failing_wandb_never_kills_the_run(tmp_path):
    """logger.mode=online without an API key: the run finishes, offline, and says how to sync."""
    run_dir, out = one_run(tmp_path, "logger.mode=online")
    assert out.returncode == 0, out.stderr[-3000:]
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 1 and 0.0 <= rows[0]["eval/success_rate"] <= 1.0
    text = out.stdout + out.stderr
    assert "could not go online" in text and "wandb sync " in text
    assert list((run_dir / "wandb").glob("offline-run-*"))  # the fallback run that `wandb sync` uploads


def test_wandb_that_cannot_start_at_all_leaves_local_files(tmp_path, monkeypatch, caplog):
    import torchrl.record.loggers as loggers

    def broken(*args, **kwargs):
        raise ConnectionError("no network")

    monkeypatch.setattr(loggers, "WandbLogger", broken)
    with caplog.at_level(logging.WARNING):
        writer = MetricsWriter(tmp_path, "wandb", {"name": "r", "project": "p", "mode": "online"})
    assert writer.wandb_run is None
    assert "wandb could not start" in caplog.text and "no network" in caplog.text
    writer.log({"epoch": 1, "env_steps": 10, "eval/success_rate": 0.5, "train/x": float("nan")})
    writer.close()
    assert json.loads((tmp_path / "metrics.jsonl").read_text()) == {
        "epoch": 1,
        "env_steps": 10,
        "eval/success_rate": 0.5,
        "train/x": None,
    }
    assert (tmp_path / "metrics.csv").read_text().splitlines()[0] == "epoch,env_steps,eval/success_rate,train/x"


def test_conventions_name_group_tags_job_type(tmp_path, monkeypatch):
    """In-process offline run: the run object carries the conventions; WANDB_MODE is left as it was."""
    import wandb

    for key, sub in (("WANDB_CONFIG_DIR", "cfg"), ("WANDB_CACHE_DIR", "cache"), ("WANDB_DATA_DIR", "data")):
        monkeypatch.setenv(key, str(tmp_path / sub))
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("WANDB_MODE", "offline")
    config = {
        "env": {"name": "maze_b"},
        "curriculum": {"name": "vds"},
        "algo": {"her": {"enabled": False}},
        "logger": {"group": None},
        "seed": 2,
    }
    kwargs = {
        "name": "maze_b-vds-seed2",
        "project": "vds_test",
        "mode": "offline",
        "group": "maze_b-vds",
        "tags": ["mine"],
        "config": config,
        "settings": wandb.Settings(console="off", init_timeout=30),
    }
    writer = MetricsWriter(tmp_path, "wandb", kwargs)
    try:
        r = writer.wandb_run
        assert r is not None and writer.wandb_mode == "offline"
        assert (r.name, r.group, r.job_type, r.project) == ("maze_b-vds-seed2", "maze_b-vds", "train", "vds_test")
        assert set(r.tags) == {"mine", "maze_b", "vds", "no_her"}
        assert r.config["seed"] == 2 and r.config["curriculum"]["name"] == "vds"
        writer.log({"epoch": 1, "env_steps": 100, "eval/success_rate": 0.25, "time/epoch_s": 1.0})
        assert (writer.wandb_dir / "files" / "resolved_config.yaml").is_file()
    finally:
        writer.close()
    assert os.environ["WANDB_MODE"] == "offline"  # torchrl's process-wide "dryrun" was undone


def test_conventions_without_hydra():
    kw = wandb_conventions({"name": "n", "group": "g", "tags": ["a"], "config": {"env": {"name": "e"}}})
    assert kw["group"] == "g" and kw["tags"] == ["a", "e"] and kw["job_type"] == "train"
    assert wandb_conventions({"name": "n", "job_type": "eval"})["job_type"] == "eval"

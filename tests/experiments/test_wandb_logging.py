"""wandb conventions, offline runs and failing wandb; nothing here reaches the network.

The subprocess runs point ``WANDB_BASE_URL`` at a closed loopback port and have no API key,
so an online attempt fails at once (no key) and falls back to an offline run.
"""

from __future__ import annotations

import json
import logging
import math
import os

import pytest
from exp_helpers import FAST, offline_env, run, vds_train
from omegaconf import OmegaConf

from vds_torchrl.config import LoggerConfig
from vds_torchrl.trainers.metrics import make_metrics_sink, wandb_conventions, wandb_kwargs


def run_cfg(backends, **logger):
    """A run config with what the sink reads (the trainer is not needed): the logger group is the real schema."""
    return OmegaConf.create(
        {
            "env": {"name": "maze_b"},
            "curriculum": {"name": "vds"},
            "algo": {"her": {"enabled": False}},
            "seed": 2,
            "logger": OmegaConf.structured(LoggerConfig(backends=backends, **logger)),
        }
    )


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
    run_dir, out = one_run(tmp_path, "seed=7", "logger.tags=[smoke]", "logger.backends=[csv,wandb]")
    assert out.returncode == 0, out.stderr[-3000:]
    assert len((run_dir / "metrics.jsonl").read_text().splitlines()) == 1
    assert len((run_dir / "csv" / "scalars" / "eval" / "success_rate.csv").read_text().splitlines()) == 1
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
    (row,) = rows
    # FAST: 2 cycles x 2 envs x T = 10 steps, each counted once; the epoch's losses are numbers
    assert (row["epoch"], row["env_steps"]) == (1, 2 * 2 * 10)
    assert all(math.isfinite(row[k]) for k in ("train/loss_critic", "train/loss_actor", "train/q_mean"))
    assert 2 * row["eval/success_rate"] == round(2 * row["eval/success_rate"])  # 1 rollout x 2 envs
    text = out.stdout + out.stderr
    assert "could not go online" in text and "wandb sync " in text
    assert list((run_dir / "wandb").glob("offline-run-*"))  # the fallback run that `wandb sync` uploads


def test_wandb_that_cannot_start_at_all_leaves_local_files(tmp_path, monkeypatch, caplog):
    import torchrl.record.loggers as loggers

    def broken(*args, **kwargs):
        raise ConnectionError("no network")

    monkeypatch.setattr(loggers, "WandbLogger", broken)
    with caplog.at_level(logging.WARNING):
        sink = make_metrics_sink(run_cfg(["csv", "wandb"], mode="online"), tmp_path)
    assert sink.wandb_run is None and sink.wandb_run_id is None and list(sink.loggers) == ["csv"]
    assert "wandb could not start" in caplog.text and "no network" in caplog.text
    sink.log({"epoch": 1, "env_steps": 10, "eval/success_rate": 0.5, "train/x": float("nan")})
    sink.close()
    assert json.loads((tmp_path / "metrics.jsonl").read_text()) == {
        "epoch": 1,
        "env_steps": 10,
        "eval/success_rate": 0.5,
        "train/x": None,
    }
    scalars = tmp_path / "csv" / "scalars"
    assert (scalars / "eval" / "success_rate.csv").read_text() == "10,0.5\n"  # step = env_steps
    assert (scalars / "train" / "x.csv").read_text() == "10,nan\n"


def test_conventions_name_group_tags_job_type(tmp_path, monkeypatch):
    """In-process offline run: the run object carries the conventions; WANDB_MODE is left as it was."""
    for key, sub in (("WANDB_CONFIG_DIR", "cfg"), ("WANDB_CACHE_DIR", "cache"), ("WANDB_DATA_DIR", "data")):
        monkeypatch.setenv(key, str(tmp_path / sub))
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_CONSOLE", "off")
    cfg = run_cfg(["wandb"], project="vds_test", tags=["mine"])
    sink = make_metrics_sink(cfg, tmp_path, wandb_run_id="vdstest1")
    try:
        r = sink.wandb_run
        assert r is not None and sink.wandb_mode == "offline" and sink.wandb_run_id == "vdstest1"
        assert (r.name, r.group, r.job_type, r.project) == ("maze_b-vds-seed2", "maze_b-vds", "train", "vds_test")
        assert set(r.tags) == {"mine", "maze_b", "vds", "no_her"}
        assert r.config["seed"] == 2 and r.config["curriculum"]["name"] == "vds"
        assert r.config["logger"]["backends"] == ["wandb"] and r.config["logger"]["mode"] == "offline"  # enums as str
        sink.log({"epoch": 1, "env_steps": 100, "eval/success_rate": 0.25, "time/epoch_s": 1.0})
        assert (sink.wandb_dir / "files" / "resolved_config.yaml").is_file()
        assert not (tmp_path / "csv").exists()  # csv only when asked for
    finally:
        sink.close()
    assert os.environ["WANDB_MODE"] == "offline"  # torchrl's process-wide "dryrun" was undone


def test_wandb_kwargs_of_a_run_config():
    cfg = run_cfg(["wandb"], group="mine", mode="online")
    kw = wandb_kwargs(cfg, "abc")
    assert (kw["name"], kw["group"], kw["mode"], kw["id"], kw["job_type"]) == (
        "maze_b-vds-seed2",
        "mine",
        "online",
        "abc",
        "train",
    )
    assert "id" not in wandb_kwargs(run_cfg(["wandb"]))
    assert wandb_kwargs(run_cfg(["wandb"]))["group"] == "maze_b-vds"
    with pytest.raises(ValueError, match="unknown logger.backends"):
        make_metrics_sink(OmegaConf.create({"logger": {"backends": ["tensorboard"]}}), "unused")


def test_conventions_without_hydra():
    kw = wandb_conventions({"name": "n", "group": "g", "tags": ["a"], "config": {"env": {"name": "e"}}})
    assert kw["group"] == "g" and kw["tags"] == ["a", "e"] and kw["job_type"] == "train"
    assert wandb_conventions({"name": "n", "job_type": "eval"})["job_type"] == "eval"

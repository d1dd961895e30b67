"""Launcher configs: the plugins' own (joblib, submitit_slurm) and our presets (parallel, slurm) compose."""

from __future__ import annotations

import os

import yaml
from exp_helpers import compose_hydra, offline_env, run, vds_train
from omegaconf import OmegaConf

SLURM_FIELDS = (
    "partition",
    "timeout_min",
    "cpus_per_task",
    "gpus_per_node",
    "gpus_per_task",
    "mem_gb",
    "account",
    "setup",
)


def cfg_hydra(tmp_path, launcher: str) -> dict:
    out = run(
        [*vds_train(), f"hydra/launcher={launcher}", "--cfg", "hydra"], offline_env(tmp_path), timeout=120, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return yaml.safe_load(out.stdout)["hydra"]


def test_default_launcher_is_basic():
    assert compose_hydra([]).hydra.launcher._target_.endswith("BasicLauncher")


def test_cli_joblib_cfg_hydra(tmp_path):
    launcher = cfg_hydra(tmp_path, "joblib")["launcher"]
    assert launcher["_target_"].endswith("JoblibLauncher")
    assert "n_jobs" in launcher


def test_cli_submitit_slurm_cfg_hydra(tmp_path):
    launcher = cfg_hydra(tmp_path, "submitit_slurm")["launcher"]
    assert launcher["_target_"].endswith("SlurmLauncher")
    assert set(SLURM_FIELDS) <= set(launcher)


def test_parallel_preset_pins_threads():
    cfg = compose_hydra(["hydra/launcher=parallel", "hydra.launcher.n_jobs=3", "hydra.job.env_set.OMP_NUM_THREADS='2'"])
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    assert cfg.hydra.launcher.n_jobs == 3
    assert cfg.hydra.job.env_set.OMP_NUM_THREADS == "2" and cfg.hydra.job.env_set.MKL_NUM_THREADS == "1"
    assert cfg.trainer.num_threads is None  # the job config is untouched by the launcher preset


def test_slurm_preset_makes_the_sbatch_script(tmp_path, monkeypatch):
    """The preset's fields reach sbatch: build the submission script as the plugin does (no cluster needed)."""
    import submitit
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf

    cfg = compose_hydra(
        [
            "hydra/launcher=slurm",
            "hydra.launcher.partition=gpu",
            "hydra.launcher.gpus_per_task=1",
            "hydra.launcher.timeout_min=90",
            f"hydra.sweep.dir={tmp_path}",
        ]
    )
    params = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    assert params.pop("_target_").endswith("SlurmLauncher")
    # submitit only checks that srun exists before it writes the script
    fake_bin = tmp_path / "bin"
    fake_bin.mkdir()
    (fake_bin / "srun").write_text("#!/bin/sh\nexit 0\n")
    (fake_bin / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake_bin}{os.pathsep}{os.environ['PATH']}")
    executor = submitit.AutoExecutor(
        cluster="slurm", folder=params.pop("submitit_folder"), slurm_max_num_timeout=params.pop("max_num_timeout")
    )
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in params.items()})
    script = executor._executor._make_submission_file_text("vds-train", "uid")
    for line in (
        "#SBATCH --partition=gpu",
        "#SBATCH --time=90",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --gpus-per-task=1",
        "#SBATCH --mem=4GB",
        "export OMP_NUM_THREADS=$SLURM_CPUS_PER_TASK",
    ):
        assert line in script, script

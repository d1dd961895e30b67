"""vds-eval: a checkpoint's policy, evaluated on seeded uniform goals."""

from __future__ import annotations

import json

import pytest

from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.evaluate import evaluate_checkpoint, main


def test_checkpoint_scores_what_the_live_policy_scores(compose, tiny, tmp_path):
    """Same eval seed, same goals: the reloaded policy (networks and normaliser) matches the trained one."""
    trainer = Trainer(compose([*tiny, "env=fetch_push", "seed=4"]), tmp_path / "run")
    trainer.train()
    trainer.eval_env.set_seed(11)
    trainer.cfg.trainer.n_test_rollouts = 5
    live = trainer.evaluate()
    trainer.close()

    result = evaluate_checkpoint(tmp_path / "run", episodes=9, seed=11)  # 5 rollouts of 2 envs
    assert result["episodes"] == 10 and result["epoch"] == 1 and result["env_steps"] == trainer.env_steps
    assert (result["eval/success_rate"], result["eval/success_at_start"]) == live
    assert evaluate_checkpoint(tmp_path / "run", episodes=9, seed=11) == result


def test_cli_reports_bad_checkpoints_and_keeps_going(compose, tiny, tmp_path, capsys):
    trainer = Trainer(compose([*tiny, "seed=1"]), tmp_path / "run")
    trainer.train()
    trainer.close()
    broken = tmp_path / "broken.pt"
    broken.write_bytes((tmp_path / "run" / "checkpoint.pt").read_bytes()[:1000])
    out = tmp_path / "eval.json"

    status = main([str(broken), str(tmp_path / "run"), "--episodes", "4", "--json", str(out)])

    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1 and len(err) == 1 and "broken.pt" in err[0] and "Traceback" not in err[0]
    rows = json.loads(out.read_text())
    (row,) = rows
    assert row["episodes"] == 4 and (row["epoch"], row["env_steps"]) == (1, trainer.env_steps)
    assert trainer.env_steps == trainer.n_cycles * trainer.cfg.env.num_envs * trainer.T  # every step counted once
    # a score over 4 episodes (an untrained policy scores 0 on any goals, so its value says no more)
    assert 4 * row["eval/success_rate"] == round(4 * row["eval/success_rate"])


def test_config_of_an_older_checkpoint_gets_todays_defaults(compose, tiny, tmp_path):
    """A checkpoint written before a config key existed still loads (the key takes its default);
    one whose config holds a key this version does not know is refused in one line."""
    from omegaconf import OmegaConf

    from vds_torchrl.trainers.checkpoint import CheckpointError, load_checkpoint, save_atomic

    Trainer(compose([*tiny, "seed=2"]), tmp_path / "run").train()
    state = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    state.pop("format")
    saved = OmegaConf.create(state["config"])

    older = OmegaConf.to_container(saved)
    del older["env"]["workers"]  # added to the schema after the first checkpoints were written
    save_atomic({**state, "config": OmegaConf.to_yaml(older)}, tmp_path / "older.pt")
    assert evaluate_checkpoint(tmp_path / "older.pt", episodes=2)["epoch"] == 1

    alien = OmegaConf.to_container(saved)
    alien["algo"]["batch_sise"] = 3
    save_atomic({**state, "config": OmegaConf.to_yaml(alien)}, tmp_path / "alien.pt")
    with pytest.raises(CheckpointError, match=r"alien\.pt: its config does not fit this version") as err:
        evaluate_checkpoint(tmp_path / "alien.pt", episodes=2)
    assert "\n" not in str(err.value)

    save_atomic({k: v for k, v in state.items() if k != "config"}, tmp_path / "configless.pt")
    with pytest.raises(CheckpointError, match=r"configless\.pt: the checkpoint holds no run config") as err:
        evaluate_checkpoint(tmp_path / "configless.pt", episodes=2)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "run", ["maze/runs/maze_b/uniform/seed=0", "maze/runs/maze_b/vds_light/seed=1"], ids=["uniform", "vds_light"]
)
def test_a_config_written_before_the_registry_refactor_still_builds(tmp_path, run):
    """The resolved config of a committed run (written by the version before the registries) is
    translated to today's keys: it validates, and a trainer builds from it with the same settings."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from vds_torchrl.trainers.checkpoint import checkpoint_config
    from vds_torchrl.validation import validate_config

    path = Path(__file__).parents[2] / "docs" / "results" / run / ".hydra" / "config.yaml"
    old = OmegaConf.load(path)
    assert "backend" in old.logger and old.algo.her.relabel_probability is None  # the old layout
    cfg = checkpoint_config({"config": OmegaConf.to_yaml(old)}, path)
    validate_config(cfg)
    assert [str(b) for b in cfg.logger.backends] == [old.logger.backend]
    assert cfg.trainer.n_epochs == (old.trainer.n_epochs or old.env.n_epochs)
    assert cfg.trainer.n_cycles == (old.trainer.n_cycles or old.env.n_cycles)
    assert cfg.algo.her.replay_k == old.algo.her.replay_k and cfg.curriculum.method == old.curriculum.name
    assert cfg.env.max_episode_steps == (old.env.max_episode_steps or 50)
    cfg.trainer.n_epochs, cfg.algo.buffer_size, cfg.curriculum.n_candidates = 1, 10_000, 8  # build small
    Trainer(cfg, tmp_path, callbacks=[]).close()


@pytest.mark.parametrize("p", [0.5, 1.0])
def test_an_old_configs_relabel_probability_becomes_replay_k_and_validates(p):
    """Old configs set ``algo.her.relabel_probability``; 1.0 (relabel everything) is ``replay_k = inf``."""
    from omegaconf import OmegaConf

    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers.builders import actual_probability, relabel_probability
    from vds_torchrl.trainers.checkpoint import checkpoint_config
    from vds_torchrl.validation import validate_config

    old = OmegaConf.to_container(compose_config([]), resolve=True)
    del old["algo"]["her"]["replay_k"]
    old["algo"]["her"]["relabel_probability"] = p
    cfg = checkpoint_config({"config": OmegaConf.to_yaml(OmegaConf.create(old))}, "old/checkpoint.pt")
    validate_config(cfg)
    assert relabel_probability(cfg.algo.her) == pytest.approx(p) and actual_probability(cfg.algo.her) == 0.0

"""The paper's sweeps (conf/experiment/paper_*.yaml) expand to the right jobs and every job composes."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from exp_helpers import compose_hydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser

from vds_torchrl.cli import config_dir

FETCH = ["fetch_reach", "fetch_push", "fetch_pick_and_place", "fetch_slide"]
HAND = [
    "hand_reach",
    "hand_manipulate_block",
    "hand_manipulate_block_rotate_parallel",
    "hand_manipulate_block_rotate_xyz",
    "hand_manipulate_block_rotate_z",
    "hand_manipulate_egg",
    "hand_manipulate_egg_rotate",
    "hand_manipulate_pen",
    "hand_manipulate_pen_rotate",
]
MAZE = ["maze_a", "maze_b", "maze_c"]
EXPERIMENTS = {"paper_fetch": FETCH, "paper_hand": HAND, "paper_maze": MAZE}


def sweep_jobs(experiment: str) -> tuple[list[dict[str, str]], object]:
    """The jobs Hydra's basic sweeper launches for ``-m experiment=<name>`` (cartesian product of its params)."""
    cfg = compose_hydra([f"experiment={experiment}"])
    params = cfg.hydra.sweeper.params
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    axes = [[(p.key_or_group, v) for v in p.sweep_string_iterator()] for p in parsed]
    return [dict(combo) for combo in itertools.product(*axes)], cfg


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_sweep_is_envs_x_both_curricula_x_5_seeds(experiment):
    jobs, cfg = sweep_jobs(experiment)
    envs = EXPERIMENTS[experiment]
    assert len(jobs) == len(envs) * 2 * 5
    assert sorted({j["env"] for j in jobs}) == sorted(envs)
    assert {j["curriculum"] for j in jobs} == {"vds", "uniform"}
    assert {j["seed"] for j in jobs} == {str(s) for s in range(5)}
    assert str(cfg.hydra.sweep.dir).startswith(f"multirun/{experiment}/")


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_jobs_compose_with_the_papers_settings(experiment):
    envs = EXPERIMENTS[experiment]
    for env in envs:  # every swept env is an option of the env group
        assert (Path(config_dir()) / "env" / f"{env}.yaml").is_file(), env
    # composing is ~1 s each: check the first env with VDS and the last with the HER baseline
    combos = [(envs[0], "vds"), (envs[-1], "uniform")]
    for env, curriculum in combos:
        cfg = compose_hydra([f"experiment={experiment}", f"env={env}", f"curriculum={curriculum}", "seed=3"])
        assert cfg.env.name == env and cfg.curriculum.name == curriculum and cfg.seed == 3
        assert cfg.env.num_envs == 2 and cfg.trainer.n_test_rollouts == 10
        assert cfg.algo.her.enabled and cfg.algo.batch_size == 256 and cfg.algo.n_batches == 40
        c = cfg.curriculum
        assert (c.ensemble_size, c.n_candidates, c.ensemble_batch_size, c.ensemble_n_batches) == (3, 1000, 1000, 100)
        assert cfg.logger.group == f"{experiment}-{env}-{curriculum}"
        assert experiment in cfg.logger.tags
        # the default sweep layout: <sweep dir>/<env>/<curriculum choice>/seed=<n> (resolved as in a real job)
        HydraConfig.instance().set_config(cfg)
        assert cfg.hydra.sweep.subdir == f"{env}/{curriculum}/seed=3"
    # the experiment leaves the sizes to the groups, so debug=smoke still shrinks every run of the sweep
    smoke = compose_hydra([f"experiment={experiment}", "debug=smoke"])
    assert smoke.trainer.n_epochs == 1 and smoke.curriculum.ensemble_n_batches == 2 and smoke.algo.n_batches == 2


def test_paper_baselines_sweeps_every_curriculum_on_the_mazes():
    from vds_torchrl.curriculum import CURRICULA

    jobs, cfg = sweep_jobs("paper_baselines")
    assert {j["curriculum"] for j in jobs} == set(CURRICULA.names())  # every registered curriculum
    assert sorted({j["env"] for j in jobs}) == MAZE
    assert len(jobs) == len(MAZE) * len(CURRICULA.names()) * 3
    for curriculum in ("alp_gmm", "mega"):  # each job composes with its group's published defaults
        job = compose_hydra(["experiment=paper_baselines", "env=maze_b", f"curriculum={curriculum}"])
        assert job.curriculum.method == curriculum and job.logger.group == f"paper_baselines-maze_b-{curriculum}"
    assert compose_hydra(["experiment=paper_baselines", "curriculum=alp_gmm"]).curriculum.fit_every == 250


def test_paper_ant_sweeps_vds_her_and_goal_gan_on_both_ant_mazes():
    jobs, cfg = sweep_jobs("paper_ant")
    assert len(jobs) == 2 * 3 * 5
    assert sorted({j["env"] for j in jobs}) == ["ant_open", "ant_umaze"]
    assert {j["curriculum"] for j in jobs} == {"vds", "uniform", "goal_gan"}
    assert {j["seed"] for j in jobs} == {str(s) for s in range(5)}
    job = compose_hydra(["experiment=paper_ant", "env=ant_open", "curriculum=goal_gan", "seed=1"])
    assert job.env.id == "AntMaze_Open-v5" and job.env.max_episode_steps == 500 and job.curriculum.method == "goal_gan"
    # Baselines' updates per env step (40 per 100) and per target update (40) at T = 500
    steps_per_cycle = job.env.num_envs * job.env.max_episode_steps
    assert job.algo.n_batches / steps_per_cycle == 0.4 and job.algo.target_update_every == 40
    assert job.trainer.n_epochs * job.trainer.n_cycles * steps_per_cycle == 300_000
    assert job.logger.group == "paper_ant-ant_open-goal_gan"
    smoke = compose_hydra(["experiment=paper_ant", "debug=smoke"])
    assert smoke.trainer.n_epochs == 1 and smoke.algo.n_batches == 2  # debug=smoke still shrinks the run

"""Every registered curriculum behind the one interface: goals reach the episodes, runs resume exactly.

Parametrised over the curriculum registry (and one env per family), so a new curriculum is
covered the moment it is registered.
"""

from __future__ import annotations

import pytest
import torch

from vds_torchrl.config import compose_config
from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.trainers import Trainer
from vds_torchrl.validation import validate_config

TINY = ["debug=smoke", "logger=none", "algo.hidden=16", "env.max_episode_steps=5", "curriculum.n_candidates=8"]
FAMILIES = ("maze_a", "fetch_reach", "hand_manipulate_block_rotate_z", "ant_umaze")
CHOOSERS = [c for c in CURRICULA.names() if c != "uniform"]


def _trainer(run_dir, env, curriculum, *extra):
    cfg = compose_config([*TINY, f"env={env}", f"curriculum={curriculum}", "seed=5", "trainer.n_epochs=2", *extra])
    return Trainer(cfg, run_dir, callbacks=[])


@pytest.mark.parametrize("env", FAMILIES)
@pytest.mark.parametrize("curriculum", CURRICULA.names())
def test_run_resumes_exactly_mid_epoch(tmp_path, env, curriculum, without_timings):
    reference = _trainer(tmp_path / "ref", env, curriculum)
    expected = without_timings(reference.train())
    reference.close()
    first = _trainer(tmp_path / "run", env, curriculum)
    first.run_cycle(first.progress)  # stop after one cycle of epoch 1 ...
    (tmp_path / "run").mkdir(exist_ok=True)
    first.save_checkpoint()
    first.close()
    resumed = _trainer(tmp_path / "run", env, curriculum)
    resumed.resume_from(tmp_path / "run")  # ... and continue from the checkpoint alone
    assert without_timings(resumed.train()) == expected
    resumed.close()


@pytest.mark.parametrize("curriculum", CHOOSERS)
def test_the_curriculum_goals_are_the_episodes_goals(tmp_path, curriculum):
    trainer = _trainer(tmp_path, "maze_a", curriculum, "trainer.n_epochs=1")
    rollouts = []
    collect = trainer.collect
    trainer.collect = lambda: rollouts.append(collect()) or rollouts[-1]
    trainer.train()
    goals = torch.cat([r.get(K.desired_goal) for r in rollouts])  # [episodes, T, 2]
    assert torch.equal(goals, goals[:, :1].expand_as(goals))  # one goal per episode
    # the last chosen goals are those of the last episodes, and they are valid maze goals
    recent = trainer.curriculum.recent_goals
    assert recent is not None
    torch.testing.assert_close(recent[-2:], goals[-2:, 0])
    assert trainer.base_env.family.is_free(goals[:, 0]).all()
    trainer.close()


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["curriculum=nope"], "curriculum"),
        (["curriculum=riac", "curriculum.region_min_fraction=0.7"], "curriculum.region_min_fraction"),
        (["curriculum=alp_gmm", "curriculum.gmm_max_components=1"], "curriculum.gmm_max_components"),
        (["curriculum=alp_gmm", "curriculum.random_ratio=1.5"], "curriculum.random_ratio"),
        (["curriculum=goal_gan", "curriculum.goid_high=0.05"], "curriculum.goid_high"),
        (["curriculum=mega", "curriculum.kde_bandwidth=0"], "curriculum.kde_bandwidth"),
        (["curriculum=omega", "curriculum.cutoff_success_high=0.2"], "curriculum.cutoff_success_high"),
    ],
)
def test_bad_curriculum_settings_fail_in_one_line(overrides, key):
    with pytest.raises(Exception) as info:  # noqa: PT011 - Hydra's error for an unknown choice, ours for ranges
        validate_config(compose_config(["env=maze_a", *overrides]))
    message = str(info.value)
    assert key in message
    if isinstance(info.value, ConfigError):
        assert "\n" not in message and "set " in message

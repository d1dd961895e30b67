"""ALP-GMM and Covar-GMM: they find the region that improves, bootstrap uniformly, resume exactly."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch
from scipy.stats import kstest

from vds_torchrl.curriculum.alp_gmm import ALPGMMTeacher
from vds_torchrl.curriculum.covar_gmm import CovarGMMTeacher
from vds_torchrl.curriculum.teacher import BoxTeacherCurriculum
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.trainers import Trainer

TEACHERS = [ALPGMMTeacher, CovarGMMTeacher]
# small fits (<= 5 Gaussians on 200 points) keep each simulated run well under a second
SETTINGS = dict(
    random_ratio=0.2, bootstrap_episodes=100, fit_every=100, fit_window=200, min_components=2, max_components=5
)
REGION = 0.3  # the progress region x < REGION holds 30 % of the box
RISE = 1500  # episodes over which the region's return climbs from 0 to 1
P_CRIT = 1e-3  # false-alarm rate of each uniformity test


def region_return(points: np.ndarray, episode: int) -> np.ndarray:
    """Goals with x < REGION get better with time (return episode / RISE); the rest stay at 0."""
    return np.where(points[:, 0] < REGION, min(1.0, episode / RISE), 0.0)


def run(teacher, episodes: int, batch: int = 20, start: int = 0) -> None:
    """Let the teacher choose ``episodes`` goals in batches and learn from their region returns."""
    for episode in range(start, start + episodes, batch):
        points = teacher.sample(batch)
        teacher.update(points, region_return(points, episode), np.zeros(batch))


def assert_uniform(samples: np.ndarray) -> None:
    for j in range(samples.shape[1]):
        assert kstest(samples[:, j], "uniform").pvalue > P_CRIT, j


@pytest.mark.parametrize("cls", TEACHERS)
def test_goals_concentrate_where_the_return_improves(cls) -> None:
    teacher = cls(2, np.random.default_rng(0), **SETTINGS)
    # 1000 episodes = 10 fits, while the region's return is still rising (1000 < RISE), so the
    # region shows learning progress at the end; with choices by mixture weight instead of
    # progress the share stays near the uniform 0.3 (0.22-0.38 over 5 seeds), with progress ~0.99
    run(teacher, 1000)
    assert teacher.metrics()["gmm_fits"] == 10
    teacher.random_ratio = 0.0  # the mixture's goals only
    share = (teacher.sample(4000)[:, 0] < REGION).mean()
    assert share > 0.6, share
    # the density agrees: higher in the region than outside it
    inside, outside = teacher.density(np.array([[0.15, 0.5]])), teacher.density(np.array([[0.7, 0.5]]))
    assert inside[0] > 3 * outside[0]


@pytest.mark.parametrize("cls", TEACHERS)
def test_bootstrap_goals_are_uniform(cls) -> None:
    teacher = cls(2, np.random.default_rng(1), **{**SETTINGS, "bootstrap_episodes": 300})
    run(teacher, 280)  # two fit times (100, 200) pass inside the bootstrap: no fit yet
    assert teacher.metrics()["gmm_fits"] == 0
    samples = teacher.sample(4000)
    assert_uniform(samples)
    assert abs((samples[:, 0] < REGION).mean() - REGION) < 0.03  # 4 sigma of a binomial share
    np.testing.assert_array_equal(teacher.density(samples[:10]), np.ones(10))
    assert teacher.metrics()["uniform_share"] == 1.0
    run(teacher, 20, start=280)  # episode 300 ends the bootstrap and is a fit time
    assert teacher.metrics()["gmm_fits"] == 1
    assert (teacher.sample(4000)[:, 0] < REGION).mean() > 0.4


@pytest.mark.parametrize("cls", TEACHERS)
def test_random_ratio_one_is_uniform_and_goals_stay_in_the_box(cls) -> None:
    teacher = cls(3, np.random.default_rng(2), **SETTINGS)
    run(teacher, 400, batch=25)
    assert teacher.metrics()["gmm_fits"] == 4
    teacher.random_ratio = 0.0  # Gaussians near the box faces: clipping must keep draws inside
    mixture = teacher.sample(4000)
    assert (mixture >= 0).all() and (mixture <= 1).all()
    assert (mixture == 0).any() and (mixture == 1).any()  # some draws fell outside and were clipped onto a face
    teacher.random_ratio = 1.0
    uniform = teacher.sample(4000)
    assert (uniform >= 0).all() and (uniform <= 1).all()
    assert_uniform(uniform)
    np.testing.assert_allclose(teacher.density(uniform[:10]), np.ones(10))


def _reloaded(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)  # as checkpoints load: tensors and plain values only


@pytest.mark.parametrize("cls", TEACHERS)
def test_state_dict_resumes_exactly(cls) -> None:
    teacher = cls(2, np.random.default_rng(3), **SETTINGS)
    if cls is ALPGMMTeacher:
        teacher.KNN_BUFFER = 64  # so the saved state has both a KD-tree and newer episodes outside it
    run(teacher, 250, batch=10)
    state = _reloaded(teacher.state_dict())
    copy = cls(2, np.random.default_rng(99), **SETTINGS)
    if cls is ALPGMMTeacher:
        copy.KNN_BUFFER = teacher.KNN_BUFFER
        assert 0 < state["tree_size"] < state["episodes"]
    copy.load_state_dict(state)
    copy.rng.bit_generator.state = teacher.rng.bit_generator.state
    np.testing.assert_array_equal(copy.sample(100), teacher.sample(100))
    # continuing both through more fits (and tree rebuilds) keeps them identical
    for episode in range(250, 420, 17):
        points = teacher.sample(17)
        np.testing.assert_array_equal(copy.sample(17), points)
        returns = region_return(points, episode)
        teacher.update(points, returns, np.zeros(17))
        copy.update(points, returns, np.zeros(17))
    assert teacher.metrics() == copy.metrics()
    grid = np.random.default_rng(0).random((50, 2))
    np.testing.assert_array_equal(copy.density(grid), teacher.density(grid))


def test_alp_is_the_return_change_from_the_nearest_earlier_goal() -> None:
    rng = np.random.default_rng(4)
    teacher = ALPGMMTeacher(2, rng, **{**SETTINGS, "fit_every": 10**9})  # no fits: ALPs only
    teacher.KNN_BUFFER = 16  # several tree rebuilds, batches straddling them
    points, returns = rng.random((300, 2)), rng.random(300)
    start = 0
    for size in [1, 3, 7, 40, 2, 16, 33, 5, 100, 93]:  # sums to 300
        teacher.update(points[start : start + size], returns[start : start + size], np.zeros(size))
        start += size
    expected = np.zeros(300)
    for i in range(6, 300):  # episode-by-episode, over all earlier episodes of every batch
        nearest = np.linalg.norm(points[:i] - points[i], axis=1).argmin()
        expected[i] = abs(returns[i] - returns[nearest])
    np.testing.assert_allclose(teacher.state_dict()["alps"].numpy(), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("curriculum", ["alp_gmm", "covar_gmm"])
def test_smoke_run_through_the_trainer(compose, tiny, tmp_path, curriculum) -> None:
    cfg = compose(
        [
            *tiny,
            "env=maze_a",
            f"curriculum={curriculum}",
            "curriculum.fit_every=4",
            "curriculum.bootstrap_episodes=2",
            "trainer.n_epochs=2",
            "trainer.num_threads=1",
            "device=cpu",
        ]
    )
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    assert isinstance(trainer.curriculum, BoxTeacherCurriculum)
    rollouts = []
    collect = trainer.collect
    trainer.collect = lambda: rollouts.append(collect()) or rollouts[-1]
    history = trainer.train()
    for m in history:
        curriculum_metrics = {k: v for k, v in m.items() if k.startswith("curriculum/")}
        assert curriculum_metrics and all(math.isfinite(v) for v in curriculum_metrics.values()), m
    # 2 epochs x 2 cycles x 2 envs = 8 episodes: fits after episodes 4 and 8, the later goals come from a mixture
    assert history[-1]["curriculum/gmm_fits"] == 2
    assert history[-1]["curriculum/episodes"] == 8
    goals = torch.cat([r.get(K.desired_goal)[:, 0] for r in rollouts])
    assert goals.shape == (8, 2)
    assert trainer.base_env.family.is_free(goals).all()
    trainer.close()

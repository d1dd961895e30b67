"""RIAC and GoalGAN box teachers: where they send goals, uniform fallbacks, exact resume, runs in the Trainer."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from vds_torchrl.curriculum.goal_gan import GoalGANTeacher
from vds_torchrl.curriculum.riac import RIACTeacher, window_alp
from vds_torchrl.curriculum.teacher import BoxTeacherCurriculum
from vds_torchrl.trainers import Trainer

# chi-square critical value, 9 degrees of freedom (10 bins), p = 1e-4 (the test's false-alarm rate)
CHI2_CRIT_DF9 = 33.72
# a GAN small and short enough for a test: one training takes ~0.1 s on one CPU thread
TINY_GAN = {"hidden": 32, "iterations": 100, "update_size": 100}


def chi_square_uniform(x: np.ndarray, bins: int = 10) -> float:
    counts = np.histogram(x, bins=bins, range=(0.0, 1.0))[0]
    expected = len(x) / bins
    return float(((counts - expected) ** 2 / expected).sum())


def assert_uniform(points: np.ndarray) -> None:
    assert ((points >= 0) & (points <= 1)).all()
    for d in range(points.shape[1]):
        assert chi_square_uniform(points[:, d]) < CHI2_CRIT_DF9, d


def progress_task(points: np.ndarray, episode: int) -> np.ndarray:
    """Return rises from 0 to 1 over 4000 episodes for goals with x < 0.3; 0 everywhere else."""
    return np.where(points[:, 0] < 0.3, min(1.0, episode / 4000), 0.0)


def band_task(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Success 1 for x < 0.2, 0 for x > 0.6, a fair coin in between."""
    p = np.where(points[:, 0] < 0.2, 1.0, np.where(points[:, 0] > 0.6, 0.0, 0.5))
    return (rng.random(len(points)) < p).astype(np.float64)


def run_riac(teacher: RIACTeacher, cycles: int, batch: int = 16, start: int = 0) -> int:
    episode = start
    for _ in range(cycles):
        points = teacher.sample(batch)
        returns = progress_task(points, episode)
        teacher.update(points, returns, returns)
        episode += batch
    return episode


def run_gan(teacher: GoalGANTeacher, cycles: int, task_rng: np.random.Generator, batch: int = 16) -> None:
    for _ in range(cycles):
        points = teacher.sample(batch)
        success = band_task(points, task_rng)
        teacher.update(points, success, success)


# ---------------------------------------------------------------------- RIAC
def test_window_alp_compares_the_newer_half_with_the_older_half() -> None:
    assert window_alp(np.array([0.0, 1.0])) == 0.0  # too few points
    assert window_alp(np.array([0.0, 0.0, 1.0, 1.0])) == pytest.approx(1.0)
    assert window_alp(np.array([1.0, 1.0, 0.0, 0.0])) == pytest.approx(1.0)  # absolute: forgetting counts too
    assert window_alp(np.array([0.0, 0.0, 0.0, 1.0, 1.0])) == pytest.approx(1.0)  # odd: the older half has 3


def test_riac_sends_goals_where_the_return_improves() -> None:
    teacher = RIACTeacher(2, np.random.default_rng(0), random_ratio=0.2, min_fraction=0.1667)
    # 2400 episodes: 12 windows of 200, enough for several splits, while the progress region's
    # return (0 -> 1 over 4000 episodes) still rises, so its ALP stays positive
    run_riac(teacher, cycles=150)
    assert teacher.num_regions > 1
    sides = teacher.high - teacher.low
    assert (sides >= 0.1667 - 1e-12).all()  # no child thinner than the minimum side
    assert np.isclose(np.prod(sides, axis=-1).sum(), 1.0)  # the leaves tile the box
    teacher.random_ratio = 0.0  # the ALP mode alone
    points = teacher.sample(10_000)
    # uniform share 0.3; cuts are random, so leaves around x = 0.3 spill over it (seeds 0-9: 0.79-0.96)
    assert (points[:, 0] < 0.3).mean() > 0.7
    # the density of figures agrees with the sampling: higher in the progress region than outside
    density = teacher.density(np.array([[0.1, 0.5], [0.9, 0.5]]))
    assert density[0] > 5 * density[1]


def test_riac_with_all_alp_zero_samples_leaves_uniformly() -> None:
    teacher = RIACTeacher(2, np.random.default_rng(1), random_ratio=0.0, max_points=20)
    for _ in range(20):  # constant returns: splits happen (windows fill) but every ALP stays 0
        points = teacher.sample(16)
        teacher.update(points, np.zeros(16), np.zeros(16))
    assert teacher.num_regions > 1 and teacher.alp.max() == 0.0
    counts = np.bincount(teacher.leaf_of(teacher.sample(20_000)), minlength=teacher.num_regions)
    # uniform over leaves (not over the box): every leaf ~ 1/L of the goals, whatever its size
    np.testing.assert_allclose(counts / counts.sum(), 1 / teacher.num_regions, atol=0.02)


def test_riac_random_ratio_one_is_uniform_over_the_box() -> None:
    teacher = RIACTeacher(2, np.random.default_rng(2), random_ratio=1.0)
    run_riac(teacher, cycles=150)
    assert teacher.num_regions > 1  # the regions exist but are not used
    assert_uniform(teacher.sample(20_000))
    np.testing.assert_allclose(teacher.density(np.random.default_rng(0).random((50, 2))), 1.0)


# ---------------------------------------------------------------------- GoalGAN
def test_goal_gan_generates_goals_of_intermediate_difficulty() -> None:
    teacher = GoalGANTeacher(2, np.random.default_rng(0), **TINY_GAN)
    task_rng = np.random.default_rng(10)
    # 50 cycles of 16 episodes = 400 labelled goals (2 tries each) = 4 trainings
    run_gan(teacher, cycles=50, task_rng=task_rng)
    assert teacher.trainings >= 3
    x = teacher.generate(4_000)[:, 0]
    # uniform share of the band: 0.4; the trained generator puts most of its goals there (seeds 0-9: >= 0.83)
    assert ((x >= 0.2) & (x <= 0.6)).mean() > 0.7
    proposals = teacher.sample(4_000)  # the noisy proposals and replays too
    assert ((proposals >= 0) & (proposals <= 1)).all()
    assert ((proposals[:, 0] >= 0.15) & (proposals[:, 0] <= 0.65)).mean() > 0.7
    assert len(teacher.old_goals) and ((teacher.old_goals[:, 0] >= 0.2) & (teacher.old_goals[:, 0] <= 0.6)).all()


def test_goal_gan_labels_a_goal_after_all_its_tries() -> None:
    teacher = GoalGANTeacher(2, np.random.default_rng(3), rollouts_per_goal=3, update_size=1000, hidden=8)
    first = teacher.sample(4)
    assert len(teacher.queue) == 8  # each new goal comes back twice more
    second, third = teacher.sample(4), teacher.sample(4)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, third)
    teacher.update(first, np.zeros(4), np.array([1.0, 0.0, 1.0, 0.0]))
    teacher.update(second, np.zeros(4), np.array([1.0, 0.0, 0.0, 0.0]))
    assert teacher.goals == [] and len(teacher.pending) == 4  # not labelled before its third try
    teacher.update(third, np.zeros(4), np.array([1.0, 0.0, 0.0, 1.0]))
    # mean successes 1, 0, 1/3, 1/3: only the last two are of intermediate difficulty
    assert teacher.labels == [False, False, True, True] and not teacher.pending
    np.testing.assert_allclose(teacher.old_goals, first[2:].astype(np.float32))


def test_goal_gan_is_uniform_before_its_first_training() -> None:
    teacher = GoalGANTeacher(3, np.random.default_rng(4), rollouts_per_goal=1, **TINY_GAN)
    assert_uniform(teacher.sample(20_000))
    assert teacher.trainings == 0
    np.testing.assert_allclose(teacher.density(np.random.default_rng(0).random((50, 3))), 1.0)


# ---------------------------------------------------------------------- exact resume
def roundtrip(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def resumed(teacher, build):
    """A fresh teacher (another seed) given the old one's state and numpy stream."""
    fresh = build(np.random.default_rng(12345))
    fresh.load_state_dict(roundtrip(teacher.state_dict()))
    fresh.rng.bit_generator.state = roundtrip(teacher.rng.bit_generator.state)
    return fresh


def test_riac_resumes_exactly() -> None:
    def build(rng):
        return RIACTeacher(2, rng, max_points=50)

    teacher = build(np.random.default_rng(5))
    episode = run_riac(teacher, cycles=40)
    assert teacher.num_regions > 1
    copy = resumed(teacher, build)
    # the same samples, and the same splits from the same episodes afterwards
    for a in (teacher, copy):
        run_riac(a, cycles=20, start=episode)
    np.testing.assert_array_equal(teacher.sample(64), copy.sample(64))
    np.testing.assert_array_equal(teacher.low, copy.low)


def test_goal_gan_resumes_exactly() -> None:
    def build(rng):
        return GoalGANTeacher(2, rng, rollouts_per_goal=2, update_size=50, iterations=20, hidden=16)

    teacher = build(np.random.default_rng(6))
    run_gan(teacher, cycles=15, task_rng=np.random.default_rng(0))  # 120 goals: 2 trainings
    teacher.sample(5)  # a queue of repeats and goals waiting for their second try
    assert teacher.trainings >= 1 and len(teacher.queue) and teacher.pending
    copy = resumed(teacher, build)
    np.testing.assert_array_equal(teacher.sample(16), copy.sample(16))
    # training after the resume (network, Adam moments, torch generator) goes the same way
    for t in (teacher, copy):
        run_gan(t, cycles=10, task_rng=np.random.default_rng(1))
    assert copy.trainings > 1
    np.testing.assert_array_equal(teacher.sample(16), copy.sample(16))
    np.testing.assert_array_equal(teacher.generate(8), copy.generate(8))


# ---------------------------------------------------------------------- through the Trainer
SMOKE = ["debug=smoke", "logger=none", "algo.hidden=32", "env=maze_a", "trainer.n_epochs=2"]
CURRICULUM_OVERRIDES = {
    "riac": ["curriculum=riac", "curriculum.region_max_points=8"],
    "goal_gan": [
        "curriculum=goal_gan",
        "curriculum.gan_update_size=2",
        "curriculum.gan_iterations=3",
        "curriculum.gan_hidden=8",
        "curriculum.gan_rollouts_per_goal=1",
        "curriculum.goid_low=0.0",  # every goal a GOID: the smoke run trains the GAN
    ],
}


@pytest.mark.parametrize("name", sorted(CURRICULUM_OVERRIDES))
def test_trainer_runs_the_curriculum(compose, tmp_path, name) -> None:
    trainer = Trainer(compose([*SMOKE, *CURRICULUM_OVERRIDES[name]]), tmp_path, callbacks=[])
    assert isinstance(trainer.curriculum, BoxTeacherCurriculum)
    metrics = trainer.train()
    assert len(metrics) == 2
    for epoch in metrics:
        assert all(np.isfinite(v) for v in epoch.values()), epoch
    last = metrics[-1]
    assert last["curriculum/episodes"] == 2 * trainer.n_cycles * trainer.cfg.env.num_envs
    if name == "riac":
        assert last["curriculum/regions"] >= 2  # the 8 episodes fill the root's window of 8: it split
    else:
        assert last["curriculum/gan_trainings"] >= 1 and last["curriculum/d_loss"] > 0
    goals = trainer.curriculum.recent_goals
    assert goals is not None and len(goals) == last["curriculum/episodes"]
    assert trainer.base_env.family.is_free(goals).all()

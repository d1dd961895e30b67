"""MEGA / OMEGA: least-density goals above the Q cutoff, the cutoff's schedule, OMEGA's alpha, the KDE."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from vds_torchrl.curriculum.density import GaussianKDE, gaussian_kde_log_density
from vds_torchrl.curriculum.mega import MEGACurriculum, OMEGACurriculum, cutoff_floor
from vds_torchrl.envs.families import DistanceThresholdFamily
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.replay.her import EpisodeReplayBuffer

T = 4  # frames per stored episode: T + 1


class FakeAgent:
    """``value(obs, g) = q(g)``; remembers the candidate goals of the last batched call."""

    def __init__(self, q=lambda g: torch.zeros(g.shape[:-1])) -> None:
        self.q, self.candidates = q, None

    def value(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        assert observation.shape[:-1] == goal.shape[:-1]
        if goal.ndim == 3:
            self.candidates = goal.clone()
        return self.q(goal)


def replay_of(achieved: torch.Tensor) -> EpisodeReplayBuffer:
    """A real episode replay holding episodes with the given achieved goals ``[n, T + 1, 2]``."""
    n = achieved.shape[0]
    replay = EpisodeReplayBuffer(10 * max(n, 1) * T, T, DistanceThresholdFamily(2, 0.05))
    zeros = torch.zeros(n, T + 1, 2)
    frames = {K.observation: zeros, K.achieved_goal: achieved, K.desired_goal: zeros, K.action: zeros}
    if n:
        replay.extend(TensorDict({**frames, K.is_success: torch.zeros(n, T + 1, 1)}, [n, T + 1]))
    return replay


def cluster_and_tail(n_cluster: int = 180, n_tail: int = 20, seed: int = 0) -> torch.Tensor:
    """Episodes whose achieved goals sit in a dense cluster at 0 (90%) or spread over [1, 3]^2 (10%)."""
    g = torch.Generator().manual_seed(seed)
    cluster = 0.05 * torch.randn(n_cluster, T + 1, 2, generator=g)
    tail = 1 + 2 * torch.rand(n_tail, T + 1, 2, generator=g)
    return torch.cat([cluster, tail])


def in_tail(goals: torch.Tensor) -> torch.Tensor:
    return (goals > 0.9).all(-1)


def mega(agent, replay, cls=MEGACurriculum, **kwargs) -> MEGACurriculum:
    settings = {"gamma": 0.98, "episode_length": 50, "rng": np.random.default_rng(0), "n_candidates": 50}
    return cls(agent, replay, kde_samples=2000, **{**settings, **kwargs})


def rollout_of(goals: torch.Tensor, success: float) -> TensorDict:
    """Finished episodes ``[n, T]`` pursuing ``goals [n, 2]``, all with the given last-step success."""
    n = goals.shape[0]
    is_success = torch.zeros(n, T, 1, dtype=torch.bool)
    is_success[:, -1] = bool(success)
    return TensorDict({K.desired_goal: goals.unsqueeze(1).expand(n, T, 2), ("next", K.is_success): is_success}, [n, T])


def propose(curriculum, n: int, goal: torch.Tensor | None = None) -> torch.Tensor:
    return curriculum.propose(torch.zeros(n, 2), torch.full((n, 2), 0.5) if goal is None else goal)


# ---------------------------------------------------------------------- the goal choice
def test_chooses_the_least_dense_achieved_goals() -> None:
    achieved = cluster_and_tail()
    replay = replay_of(achieved)
    curriculum = mega(FakeAgent(), replay)
    assert torch.equal(propose(mega(FakeAgent(), replay_of(achieved[:0])), 3), torch.full((3, 2), 0.5))  # empty buffer
    chosen = propose(curriculum, 300)
    assert in_tail(achieved.reshape(-1, 2)).float().mean() == pytest.approx(0.1)
    assert in_tail(chosen).float().mean() > 0.9  # the tail holds 10% of the achieved goals
    # each choice is a stored achieved goal, the least dense of its candidates
    assert (chosen.unsqueeze(1) == achieved.reshape(1, -1, 2)).all(-1).any(-1).all()
    log_p = curriculum.kde.log_density(curriculum.agent.candidates)
    torch.testing.assert_close(curriculum.kde.log_density(chosen), log_p.min(1).values)
    m = curriculum.epoch_metrics()
    assert m["kept_env_goal"] == 0 and m["cutoff"] == -3.0
    assert m["chosen_density"] == pytest.approx(curriculum.goal_density(chosen).mean().item(), rel=1e-4)


def test_respects_the_q_cutoff() -> None:
    achieved = cluster_and_tail()
    # the tail is out of reach: Q = -10 < cutoff = -3
    agent = FakeAgent(lambda g: torch.where(in_tail(g), -10.0, 0.0))
    chosen = propose(mega(agent, replay_of(achieved)), 300)
    assert not in_tail(chosen).any()
    # within the reachable cluster it still picks the fringe: farther out than typical cluster goals
    radius = achieved[:180].reshape(-1, 2).norm(dim=-1)
    assert chosen.norm(dim=-1).median() > radius.quantile(0.9)

    # no candidate above the cutoff: the highest-Q candidate (mrl)
    agent = FakeAgent(lambda g: -10.0 - g[..., 0])
    curriculum = mega(agent, replay_of(achieved))
    chosen = propose(curriculum, 100)
    best = agent.candidates.gather(1, agent.q(agent.candidates).argmax(1)[:, None, None].expand(-1, 1, 2))
    torch.testing.assert_close(chosen, best.squeeze(1))


def test_cutoff_follows_the_chosen_goals_success_within_its_bounds() -> None:
    floor = cutoff_floor(0.98, 50)
    assert floor == pytest.approx(-(1 - 0.98**40) / 0.02)
    curriculum = mega(FakeAgent(lambda g: torch.full(g.shape[:-1], -100.0)), replay_of(cluster_and_tail(8, 2)))

    def cycle(success: float, n: int = 10, chosen: bool = True) -> float:
        goals = propose(curriculum, n)
        curriculum.observe(rollout_of(goals if chosen else goals + 7.0, success))
        curriculum.train_cycle(curriculum.replay)
        return curriculum.cutoff

    cutoffs = [curriculum.cutoff] + [cycle(1.0) for _ in range(30)]
    steps = np.diff(cutoffs)
    assert cutoffs[0] == -3.0 and min(cutoffs) == pytest.approx(floor)  # reaches the floor, never below
    assert ((steps == -1.0) | (np.isclose(cutoffs[1:], floor) & (steps > -1.0)) | (steps == 0)).all()
    assert (steps[: math.floor(-floor) - 3] == -1.0).all()  # high success: one step down per full window
    assert cycle(0.5) == pytest.approx(floor)  # inside the band: unchanged
    assert cycle(1.0, chosen=False) == pytest.approx(floor)  # episodes on other goals do not count
    assert cycle(0.0, n=5) == pytest.approx(floor)  # a half-full window decides nothing ...
    up = [cycle(0.0, n=10) for _ in range(30)]
    assert up[0] == pytest.approx(floor + 1.0)  # ... low success raises it by one step
    assert max(up) == -3.0 and up[-1] == -3.0  # capped at cutoff_init (mrl)

    # mrl: never lower than the lowest Q of the candidates seen
    curriculum = mega(FakeAgent(lambda g: torch.full(g.shape[:-1], -5.5)), replay_of(cluster_and_tail(8, 2)))
    assert [cycle(1.0) for _ in range(5)] == [-4.0, -5.0, -5.5, -5.5, -5.5]


# ---------------------------------------------------------------------- OMEGA
def test_omega_alpha_rises_as_achieved_goals_cover_the_desired_ones() -> None:
    g = torch.Generator().manual_seed(1)
    desired = 2 * torch.rand(400, 2, generator=g) - 1  # the env's goals: uniform on [-1, 1]^2
    box = torch.rand(300, T + 1, 2, generator=g)
    reach_x = lambda goal: torch.where(goal[..., 0] > 0, -10.0, 0.0)  # noqa: E731  Q < cutoff where x > 0
    alphas, kept = [], []
    for achieved in (-1 + 0.1 * box, -1 + box, -1 + 2 * box):  # a corner, a quarter, everything
        curriculum = mega(FakeAgent(reach_x), replay_of(achieved), cls=OMEGACurriculum, n_candidates=8)
        assert curriculum.alpha == 0.0  # pure MEGA before the first fit
        goals = propose(curriculum, len(desired), desired)
        curriculum.train_cycle(curriculum.replay)
        alphas.append(curriculum.alpha)
        kept.append((goals == desired).all(-1))
        assert curriculum.epoch_metrics()["alpha"] == curriculum.alpha
    assert alphas[0] < alphas[1] < 0.1 < alphas[2] == 1.0, alphas
    # with alpha = 1 the env goal is kept, except (mrl) where its Q is below the cutoff
    torch.testing.assert_close(kept[2], desired[:, 0] <= 0)
    assert kept[0].float().mean() < 0.01  # with alpha ~ 0 MEGA chooses
    # alpha = 1 / max(b + KL, 1), the KL over the env goals of log p_dg - log p_ag
    kl = (curriculum.dg_kde.log_density(desired) - curriculum.kde.log_density(desired)).mean()
    assert 0 < kl < 1


# ---------------------------------------------------------------------- the KDE
@pytest.mark.parametrize("bandwidth", [0.1, 0.5])
def test_kde_equals_sklearn(bandwidth: float) -> None:
    from scipy.special import logsumexp
    from sklearn.neighbors import KernelDensity

    rng = np.random.default_rng(0)
    x = rng.normal([1.0, -2.0, 0.5], [0.3, 2.0, 1.0], size=(700, 3))
    q = rng.normal([1.0, -2.0, 0.5], [0.5, 3.0, 1.5], size=(300, 3))
    mean, std = x.mean(0), x.std(0) + 1e-4  # mrl's standardisation
    zx, zq = (x - mean) / std, (q - mean) / std
    expected = KernelDensity(kernel="gaussian", bandwidth=bandwidth).fit(zx).score_samples(zq)
    # sklearn's tree loses the far tail (log p < -20: errors up to 100 nats); the exact sum in fp64 there
    d = zx.shape[1]
    exact = logsumexp(-0.5 * ((zq[:, None] - zx[None]) ** 2).sum(-1) / bandwidth**2, axis=1)
    exact -= np.log(len(zx)) + 0.5 * d * np.log(2 * np.pi) + d * np.log(bandwidth)
    dense = expected > -20
    assert dense.mean() > 0.6
    np.testing.assert_allclose(exact[dense], expected[dense], rtol=0, atol=1e-6)
    raw = gaussian_kde_log_density(
        torch.as_tensor(zx, dtype=torch.float32), torch.as_tensor(zq, dtype=torch.float32), bandwidth
    )
    np.testing.assert_allclose(raw.double().numpy()[dense], expected[dense], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(raw.double().numpy(), exact, rtol=1e-5, atol=1e-4)
    # in the goals' own units: the standardisation's Jacobian on top
    kde = GaussianKDE(bandwidth).fit(torch.as_tensor(x))
    log_p = kde.log_density(torch.as_tensor(q)).double().numpy()
    np.testing.assert_allclose(log_p, exact - np.log(std).sum(), rtol=1e-5, atol=1e-4)


# ---------------------------------------------------------------------- through the trainer
@pytest.mark.parametrize("method", ["mega", "omega"])
def test_smoke_run_through_the_trainer(method: str, compose, tmp_path) -> None:
    from vds_torchrl.trainers import Trainer

    overrides = ["debug=smoke", "logger=none", "algo.hidden=32", "env=maze_a", f"curriculum={method}"]
    cfg = compose(overrides + ["curriculum.n_candidates=16", "curriculum.kde_refit_every=1", "trainer.n_epochs=2"])
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    curriculum = trainer.curriculum
    assert type(curriculum) is {"mega": MEGACurriculum, "omega": OMEGACurriculum}[method]
    history = trainer.train()
    expected = {"cutoff", "kept_env_goal", "chosen_density", "chosen_success"} | (
        {"alpha"} if method == "omega" else set()
    )
    for key in expected:
        assert math.isfinite(history[-1][f"curriculum/{key}"]), key
    assert history[0]["curriculum/kept_env_goal"] > 0  # the first cycle has nothing achieved to choose from
    recent = curriculum.recent_goals[-2:]
    stored = trainer.replay.storage._storage.get(K.achieved_goal)[: len(trainer.replay)].reshape(-1, 2)
    if method == "mega":  # the last goals are stored achieved goals
        assert (recent.unsqueeze(1) == stored.unsqueeze(0)).all(-1).any(-1).all()
    # the state loads with weights_only (tensors and plain values only) into a fresh curriculum
    buffer = io.BytesIO()
    torch.save(curriculum.state_dict(), buffer)
    buffer.seek(0)
    fresh = Trainer(cfg, tmp_path / "fresh", callbacks=[]).curriculum
    fresh.load_state_dict(torch.load(buffer, weights_only=True))
    goals = torch.rand(5, 2) * 2 - 1
    torch.testing.assert_close(fresh.goal_density(goals), curriculum.goal_density(goals))
    assert fresh.cutoff == curriculum.cutoff and fresh.rng.random() == curriculum.rng.random()


@pytest.mark.parametrize("cls", [MEGACurriculum, OMEGACurriculum])
def test_refuses_to_build_without_the_runs_replay_in_one_line(cls) -> None:
    """MEGA/OMEGA built outside vds-train without the episode replay get one line naming the fix,
    not an AttributeError at the first reset."""
    from vds_torchrl.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        mega(FakeAgent(), None, cls=cls)
    assert "\n" not in str(info.value) and "replay=" in str(info.value)

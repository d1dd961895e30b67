"""Value Disagreement Sampling: proposal distribution, goal override, wiring into the Trainer."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs import TransformedEnv

from vds_torchrl.curriculum.vds import (
    DISAGREEMENT_FUNCTIONS,
    VDSCurriculum,
    VDSGoalTransform,
    goal_probabilities,
    value_disagreement,
)
from vds_torchrl.curriculum.vds_proposal import member_std_mean
from vds_torchrl.envs.factory import make_env
from vds_torchrl.keys import DEFAULT_KEYS as K

MAZE = "vds_torchrl/MazeA-v0"
SMOKE_MAZE = ["env=maze_a", "debug=smoke", "logger=none", "algo.hidden=32", "trainer.num_threads=1", "device=cpu"]
# population std of the stub ensemble's values for the 5 fixed candidates
KNOWN_STD = torch.tensor([0.0, 0.5, 1.0, 2.0, 3.0])
# chi-square critical value, 4 degrees of freedom, p = 1e-4 (the test's false-alarm rate)
CHI2_CRIT_DF4 = 23.51


class StubEnsemble(nn.Module):
    """K = 3 values ``c_e * g[0]`` with ``c = sqrt(3/2) * (-1, 0, 1)``: population std ``|g[0]|``."""

    num_members = 3

    def __init__(self, scale: float = 1.0) -> None:
        super().__init__()
        self.register_buffer("c", scale * math.sqrt(1.5) * torch.tensor([-1.0, 0.0, 1.0]))
        self.calls: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []

    def forward(self, observation, goal, action, *, per_member=False, target=False):
        self.calls.append((observation, goal, action))
        return self.c.view(3, *([1] * (goal.ndim - 1)), 1) * goal[..., :1]


class FixedCandidates:
    """Candidate sampler returning the same N goals for every env; records its outputs."""

    def __init__(self, num_envs: int, first_coord: torch.Tensor) -> None:
        goals = torch.stack([first_coord, torch.zeros_like(first_coord)], -1)  # [N, 2]
        self.goals = goals.expand(num_envs, -1, -1).clone()
        self.outputs: list[torch.Tensor] = []

    def __call__(self, n: int) -> torch.Tensor:
        assert n == self.goals.shape[1]
        self.outputs.append(self.goals.clone())
        return self.outputs[-1]


def chi_square(counts: torch.Tensor, p: torch.Tensor) -> float:
    expected = counts.sum() * p
    return float(((counts - expected) ** 2 / expected).sum())


def ks_statistic(a: torch.Tensor, b: torch.Tensor) -> float:
    """Two-sample Kolmogorov-Smirnov statistic of 1-d samples."""
    grid = torch.cat([a, b]).sort().values
    cdf_a = torch.searchsorted(a.sort().values, grid, right=True) / a.numel()
    cdf_b = torch.searchsorted(b.sort().values, grid, right=True) / b.numel()
    return float((cdf_a - cdf_b).abs().max())


# ---------------------------------------------------------------------- sampling rule
def test_goal_probabilities_for_every_f() -> None:
    std = torch.tensor([[0.1, 0.2, 0.7]])
    expected = {
        "identity": std,
        "var": std**2,
        "square": std**2,
        "exp": std.exp(),
        "tanh": std.tanh(),
        "uniform": torch.ones_like(std),
    }
    assert set(expected) == set(DISAGREEMENT_FUNCTIONS)
    for name, w in expected.items():
        torch.testing.assert_close(goal_probabilities(std, DISAGREEMENT_FUNCTIONS[name]), w / w.sum(-1, keepdim=True))


def test_uniform_fallback_rows() -> None:
    std = torch.tensor(
        [[0.0, 0.0, 0.0, 0.0], [1.0, float("nan"), 0.0, 0.0], [1e-14, 0.0, 0.0, 0.0], [1.0, 3.0, 0.0, 0.0]]
    )
    p = goal_probabilities(std, DISAGREEMENT_FUNCTIONS["identity"])
    torch.testing.assert_close(p[:3], torch.full((3, 4), 0.25))
    torch.testing.assert_close(p[3], torch.tensor([0.25, 0.75, 0.0, 0.0]))
    # exp overflow (inf / inf) also falls back to uniform
    torch.testing.assert_close(goal_probabilities(torch.tensor([[1e4, 0.0]]), torch.exp), torch.tensor([[0.5, 0.5]]))


def test_disagreement_is_population_std(tiny_policy, tiny_ensemble) -> None:
    torch.manual_seed(0)
    env = make_env(MAZE, num_envs=2, seed=0)
    policy, ensemble = tiny_policy(env), tiny_ensemble(env, 3)
    obs, goals = torch.rand(2, 2) * 2 - 1, env.sample_goal_candidates(7)
    std, mean = value_disagreement(ensemble, policy, obs, goals)
    o = obs.unsqueeze(1).expand(2, 7, 2)
    a = policy(TensorDict({K.observation: o, K.desired_goal: goals}, [2, 7]))[K.action]
    q = ensemble(o, goals, a).squeeze(-1)
    torch.testing.assert_close(std, ((q - q.mean(0)) ** 2).mean(0).sqrt())  # ddof 0
    torch.testing.assert_close(mean, q.mean(0))
    assert not torch.allclose(std, q.std(0, correction=1))


@pytest.mark.parametrize("shape", [(2, 7), (3, 2, 1000), (5, 4, 1, 9)])
def test_member_std_mean_is_torchs_population_std_mean(shape) -> None:
    """The two-pass form the proposal uses equals ``torch.std_mean(correction=0)`` over the members."""
    q = torch.randn(*shape, generator=torch.Generator().manual_seed(0)) * 10 - 20  # Q values of HER's range
    std, mean = member_std_mean(q)
    ref_std, ref_mean = torch.std_mean(q, dim=0, correction=0)
    torch.testing.assert_close(std, ref_std, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(mean, ref_mean, rtol=1e-6, atol=1e-5)
    assert member_std_mean(q[:1].expand_as(q))[0].abs().max() < 1e-5  # members that agree do not disagree


@pytest.mark.parametrize("f", ["identity", "exp", "square"])
def test_goal_frequencies_follow_f_of_std(f: str, tiny_policy) -> None:
    torch.manual_seed(0)
    num_envs, resets = 1000, 10
    env = make_env(MAZE, num_envs=num_envs, seed=0)
    sampler = FixedCandidates(num_envs, KNOWN_STD)
    transform = VDSGoalTransform(StubEnsemble(), tiny_policy(env), 5, f, candidate_sampler=sampler)
    tenv = TransformedEnv(env, transform)
    chosen = torch.cat([tenv.reset()[K.desired_goal][:, 0] for _ in range(resets)])
    counts = (chosen.unsqueeze(-1) == KNOWN_STD).sum(0).double()
    assert counts.sum() == num_envs * resets  # every goal is one of the candidates
    p = goal_probabilities(KNOWN_STD, DISAGREEMENT_FUNCTIONS[f]).double()
    nonzero = p > 0
    assert counts[~nonzero].sum() == 0
    assert chi_square(counts[nonzero], p[nonzero]) < CHI2_CRIT_DF4 * (nonzero.sum() - 1) / 4 + 1
    # the same counts are far from uniform sampling ...
    assert chi_square(counts, torch.full((5,), 0.2, dtype=torch.float64)) > 10 * CHI2_CRIT_DF4
    # ... and, where f is not scale-free, from f applied to the sample std (ddof 1)
    if f == "exp":
        p_ddof1 = goal_probabilities(KNOWN_STD * math.sqrt(1.5), DISAGREEMENT_FUNCTIONS[f]).double()
        assert chi_square(counts, p_ddof1) > 5 * CHI2_CRIT_DF4


def test_uniform_when_all_members_agree(tiny_policy) -> None:
    torch.manual_seed(0)
    env = make_env(MAZE, num_envs=1000, seed=0)
    transform = VDSGoalTransform(
        StubEnsemble(scale=0.0), tiny_policy(env), 5, candidate_sampler=FixedCandidates(1000, KNOWN_STD)
    )
    tenv = TransformedEnv(env, transform)
    chosen = torch.cat([tenv.reset()[K.desired_goal][:, 0] for _ in range(5)])
    counts = (chosen.unsqueeze(-1) == KNOWN_STD).sum(0).double()
    assert chi_square(counts, torch.full((5,), 0.2, dtype=torch.float64)) < CHI2_CRIT_DF4
    assert transform.pop_metrics()["goal_entropy"] == pytest.approx(math.log(5), rel=1e-5)


# ---------------------------------------------------------------------- transform mechanics
def test_one_batched_call_at_the_initial_state(tiny_policy) -> None:
    env = make_env(MAZE, num_envs=2, seed=0)
    stub = StubEnsemble()
    policy = tiny_policy(env)
    policy_calls = []
    policy.register_forward_hook(lambda mod, args, out: policy_calls.append(args[0].batch_size))
    sampler = FixedCandidates(2, KNOWN_STD)
    tenv = TransformedEnv(env, VDSGoalTransform(stub, policy, 5, candidate_sampler=sampler))
    td = tenv.reset()
    assert len(stub.calls) == 1 and policy_calls == [torch.Size([2, 5])]
    obs, goals, _ = stub.calls[0]
    assert obs.shape == (2, 5, 2)
    torch.testing.assert_close(obs, td[K.observation].unsqueeze(1).expand(2, 5, 2))  # s0 of the reset
    torch.testing.assert_close(goals, sampler.outputs[0])
    # steps never call the ensemble
    tenv.rollout(3, policy, auto_reset=False, tensordict=td, break_when_any_done=False)
    assert len(stub.calls) == 1


def test_partial_reset_only_changes_masked_envs(tiny_policy, tiny_ensemble) -> None:
    env = make_env(MAZE, num_envs=2, seed=0)
    transform = VDSGoalTransform(tiny_ensemble(env), tiny_policy(env), 8)
    tenv = TransformedEnv(env, transform)
    td = tenv.reset()
    td = tenv.rand_step(td)
    before = td["next", K.desired_goal].clone()
    # as in a rollout: the reset mask rides on the carried tensordict, which keeps the others' data
    out = tenv.reset(td["next"].clone().set("_reset", torch.tensor([[True], [False]])))
    goal = out[K.desired_goal]
    torch.testing.assert_close(goal[1], before[1])
    assert not torch.equal(goal[0], before[0])
    candidates = transform.last_proposal["candidates"]
    assert candidates.shape == (1, 8, 2)
    assert (candidates[0] == goal[0]).all(-1).any()
    # from the next step on, the simulator pursues the new goal in env 0 and the old one in env 1
    tenv.rand_step(out.exclude("_reset"))
    torch.testing.assert_close(env.goal, torch.stack([goal[0], before[1]]))
    # a mask with no env set leaves everything as it is
    n = len(transform._stats)
    tenv.reset(TensorDict({"_reset": torch.zeros(2, 1, dtype=torch.bool)}, batch_size=[2]))
    assert len(transform._stats) == n


def test_metrics_and_recent_goals(tiny_policy, tiny_ensemble) -> None:
    env = make_env(MAZE, num_envs=2, seed=0)
    transform = VDSGoalTransform(tiny_ensemble(env), tiny_policy(env), 16, history=5)
    tenv = TransformedEnv(env, transform)
    goals = torch.cat([tenv.reset()[K.desired_goal] for _ in range(4)])
    torch.testing.assert_close(transform.recent_goals, goals[-5:])
    m = transform.pop_metrics()
    assert set(m) == {"disagreement_mean", "disagreement_std", "goal_entropy", "proposal_ms"}
    assert m["disagreement_mean"] > 0 and m["disagreement_std"] >= 0 and m["proposal_ms"] > 0
    assert 0 < m["goal_entropy"] <= math.log(16) + 1e-6
    assert transform.pop_metrics() == {}  # reset after reading


# ---------------------------------------------------------------------- goal override into the simulators
@pytest.mark.parametrize(
    "env_id, workers",
    [
        ("FetchReach-v4", False),
        ("FetchPush-v4", False),
        ("HandReach-v3", False),
        ("FetchPush-v4", True),  # simulators in 2 worker processes (torchrl ParallelEnv)
        ("HandManipulateBlock-v1", True),
    ],
)
def test_simulator_reward_follows_the_chosen_goal(env_id: str, workers: bool, tiny_policy, tiny_ensemble) -> None:
    torch.manual_seed(0)
    env = make_env(env_id, num_envs=2, seed=0, workers=workers)
    transform = VDSGoalTransform(tiny_ensemble(env), tiny_policy(env), 8)
    tenv = TransformedEnv(env, transform)
    td = tenv.reset()
    chosen = transform.last_proposal["chosen"]
    torch.testing.assert_close(td[K.desired_goal], chosen)
    assert (transform.last_proposal["candidates"] == chosen.unsqueeze(1)).all(-1).any(1).all()
    torch.testing.assert_close(td[K.is_success].view(-1), env.family.success(td[K.achieved_goal], chosen))
    for _ in range(3):
        td = tenv.rand_step(td)
        nxt = td["next"]
        torch.testing.assert_close(nxt[K.desired_goal], chosen)
        torch.testing.assert_close(nxt[K.reward].view(-1), env.family.reward(nxt[K.achieved_goal], chosen))
        torch.testing.assert_close(nxt[K.is_success].view(-1), env.family.success(nxt[K.achieved_goal], chosen))
        td = td["next"].clone().update({K.desired_goal: chosen})
    torch.testing.assert_close(env.simulator_goals(), chosen)  # what the simulators' own reward used
    env.close()


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "FetchPush-v4"])
def test_reachable_chosen_goal_gives_simulator_success(env_id: str, tiny_policy, tiny_ensemble) -> None:
    env = make_env(env_id, num_envs=2, seed=1)

    def achieved_now(n: int) -> torch.Tensor:  # one candidate: where the gripper/object already is
        ag = np.stack([sim._get_obs()["achieved_goal"] for sim in env.simulators])
        return torch.as_tensor(ag, dtype=torch.float32).unsqueeze(1).expand(-1, n, -1)

    tenv = TransformedEnv(
        env, VDSGoalTransform(tiny_ensemble(env), tiny_policy(env), 1, candidate_sampler=achieved_now)
    )
    td = tenv.reset()
    own_goal_success = env.family.success(
        td[K.achieved_goal], torch.as_tensor(np.stack([s._sample_goal() for s in env.simulators]))
    )
    assert not own_goal_success.any()  # the env's own goals would not be reached ...
    td[K.action] = torch.zeros(2, env.action_dim)
    nxt = tenv.step(td)["next"]
    assert (nxt[K.reward] == 0).all() and nxt[K.is_success].all()  # ... the curriculum's goal is


def test_candidates_follow_the_env_goal_distribution(tiny_policy, tiny_ensemble) -> None:
    # maze: the transform's (default) candidate path against goals of repeated env resets
    env = make_env(MAZE, num_envs=500, seed=3)
    own = torch.cat([env.reset()[K.desired_goal] for _ in range(4)])  # [2000, 2]
    tenv = TransformedEnv(
        make_env(MAZE, num_envs=500, seed=4), VDSGoalTransform(tiny_ensemble(env), tiny_policy(env), 4)
    )
    tenv.reset()
    cand = tenv.transform.sample_candidates(4).reshape(-1, 2)  # [2000, 2]
    for d in range(2):
        assert ks_statistic(cand[:, d], own[:, d]) < 0.08  # alpha = 1e-3 bound is 0.062
    assert ks_statistic(cand[:, 0] + 0.2, own[:, 0]) > 0.08  # the test can tell distributions apart

    # FetchPush: candidates at the current state against the goals of 300 resets
    push = make_env("FetchPush-v4", num_envs=2, seed=0)
    own = torch.cat([push.reset()[K.desired_goal] for _ in range(150)])  # [300, 3]
    tpush = TransformedEnv(push, VDSGoalTransform(tiny_ensemble(push), tiny_policy(push), 4))
    tpush.reset()
    cand = tpush.transform.sample_candidates(1000).reshape(-1, 3)
    for d in range(2):  # x, y uniform in the target range; z is the table height
        assert ks_statistic(cand[:, d], own[:, d]) < 0.15  # alpha = 1e-3 bound is 0.12
        assert ks_statistic(cand[:, d] + 0.1, own[:, d]) > 0.15
    torch.testing.assert_close(cand[:, 2], own[:1, 2].expand(cand.shape[0]))


# ---------------------------------------------------------------------- config + trainer
def test_presets_and_validation(compose) -> None:
    from hydra.errors import HydraException

    from vds_torchrl.errors import ConfigError
    from vds_torchrl.validation import validate_config

    paper = compose(["curriculum=vds"]).curriculum
    assert (paper.name, paper.ensemble_size, paper.n_candidates, paper.disagreement) == ("vds", 3, 1000, "identity")
    assert (paper.ensemble_batch_size, paper.ensemble_n_batches, paper.ensemble_lr) == (1000, 100, 1e-3)
    light = compose(["curriculum=vds_light"]).curriculum
    assert (light.name, light.ensemble_batch_size, light.ensemble_n_batches) == ("vds_light", 256, 40)
    # the ranges are checked at start by the schema layer, not by the builder
    for override in ["curriculum.ensemble_size=1", "curriculum.n_candidates=0", "curriculum.ensemble_lr=0"]:
        key = override.split("=")[0]
        with pytest.raises(ConfigError, match=f"^{key}="):
            validate_config(compose(["curriculum=vds", override]))
    with pytest.raises(HydraException, match="disagreement"):  # not a Disagreement: refused by Hydra
        compose(["curriculum=vds", "curriculum.disagreement=median"])


@pytest.mark.parametrize(
    ("name", "swept"),
    [
        ("ablation_f", "curriculum.disagreement"),
        ("ablation_ensemble_size", "curriculum.ensemble_size"),
        ("ablation_her", "algo"),
    ],
)
def test_ablation_experiments_sweep_5_seeds(name: str, swept: str) -> None:
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from vds_torchrl.cli import config_dir
    from vds_torchrl.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"experiment={name}"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert cfg.env.name == "fetch_push" and params.seed == "range(0,5)" and swept in params
    assert len(str(params[swept]).split(",")) >= 2
    # each swept value gets its own run folder
    assert "${" not in cfg.hydra.sweep.subdir and cfg.hydra.sweep.subdir != "fetch_push/vds/seed=0"
    assert str(cfg.hydra.sweep.dir).startswith(f"multirun/{name}/") and name in cfg.logger.tags


def _trainer(compose, tmp_path, overrides):
    from vds_torchrl.trainers import Trainer

    return Trainer(compose(SMOKE_MAZE + overrides), tmp_path)


def test_vds_smoke_run_through_the_trainer(compose, tmp_path) -> None:
    trainer = _trainer(compose, tmp_path / "a", ["curriculum=vds"])
    curriculum = trainer.curriculum
    assert isinstance(curriculum, VDSCurriculum)
    assert isinstance(trainer.train_env, TransformedEnv) and isinstance(trainer.train_env.transform, VDSGoalTransform)
    assert not isinstance(trainer.eval_env, TransformedEnv)  # evaluation stays on the env's own goals
    # the agent knows nothing of the ensemble
    agent_params = {
        id(p) for m in (trainer.agent.actor, trainer.agent.critic, trainer.agent.loss) for p in m.parameters()
    }
    agent_params |= {
        id(p)
        for opt in (trainer.agent.actor_optim, trainer.agent.critic_optim)
        for g in opt.param_groups
        for p in g["params"]
    }
    assert not agent_params & {id(p) for p in curriculum.ensemble.parameters()}
    history = trainer.train()
    m = history[-1]
    for key in ("disagreement_mean", "disagreement_std", "goal_entropy", "proposal_ms", "ensemble_loss"):
        assert math.isfinite(m[f"curriculum/{key}"]), key
    assert curriculum.recent_goals.shape == (2 * trainer.n_cycles, 2)
    # the collected episodes carry the proposed goals
    last = curriculum.transform.last_proposal["chosen"]
    stored = trainer.replay.storage.get(torch.arange(len(trainer.replay)))[K.desired_goal]
    torch.testing.assert_close(stored[-2:, 0], last)
    torch.testing.assert_close(stored[-2:], last.unsqueeze(1).expand_as(stored[-2:]))

    # checkpoint state round-trips into a fresh curriculum, and the target updater stays bound
    state = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["curriculum"]
    fresh = _trainer(compose, tmp_path / "b", ["curriculum=vds", "seed=7"]).curriculum
    fresh.load_state_dict(state)
    x = (torch.randn(4, 2), torch.rand(4, 2) * 2 - 1, torch.rand(4, 2) * 2 - 1)
    torch.testing.assert_close(fresh.ensemble(*x), curriculum.ensemble(*x))
    torch.testing.assert_close(fresh.ensemble(*x, target=True), curriculum.ensemble(*x, target=True))
    assert fresh.optimizer.state_dict()["state"].keys() == curriculum.optimizer.state_dict()["state"].keys()
    before = fresh.ensemble.target_params.data.clone()
    with torch.no_grad():
        for p in fresh.ensemble.params.values(True, True):
            p.add_(1.0)
    fresh.target_updater.step()
    torch.testing.assert_close(fresh.ensemble.target_params.data, before * 0.95 + fresh.ensemble.params.data * 0.05)


def test_uniform_reproduces_the_foundation_run(compose, tmp_path, without_timings) -> None:
    runs = []
    for i in range(2):
        trainer = _trainer(compose, tmp_path / str(i), ["curriculum=uniform", "seed=3"])
        assert trainer.train_env is not None and not isinstance(trainer.train_env, TransformedEnv)
        runs.append(without_timings(trainer.train()))
    assert runs[0] == runs[1]
    # and VDS runs are just as reproducible (its proposals draw from the seeded RNGs)
    vds = [
        without_timings(_trainer(compose, tmp_path / f"v{i}", ["curriculum=vds", "seed=3"]).train()) for i in range(2)
    ]
    assert vds[0] == vds[1]


def test_vds_run_resumes_exactly_mid_epoch(compose, tmp_path, without_timings) -> None:
    overrides = ["curriculum=vds", "seed=5", "trainer.n_epochs=2"]
    reference = without_timings(_trainer(compose, tmp_path / "ref", overrides).train())
    first = _trainer(compose, tmp_path / "run", overrides)
    first.run_cycle(first.progress)  # stop after one cycle of epoch 1 ...
    (tmp_path / "run").mkdir(exist_ok=True)
    first.save_checkpoint()
    resumed = _trainer(compose, tmp_path / "run", overrides)
    resumed.resume_from(tmp_path / "run")  # ... and continue in a fresh process state
    assert without_timings(resumed.train()) == reference


def test_vds_run_with_worker_process_envs_resumes_exactly(compose, tmp_path, without_timings) -> None:
    # config alone moves the simulators into worker processes; the proposals still reach them
    from vds_torchrl.trainers import Trainer

    cfg = compose(
        SMOKE_MAZE[1:]
        + ["env=fetch_reach", "env.workers=true", "curriculum=vds", "curriculum.n_candidates=16", "seed=5"]
    )
    trainers = [Trainer(cfg, tmp_path / "ref")]
    try:
        reference = trainers[0]
        history = reference.train()
        assert math.isfinite(history[-1]["curriculum/disagreement_mean"])
        chosen = reference.curriculum.transform.last_proposal["chosen"]
        torch.testing.assert_close(reference.base_env.simulator_goals(), chosen)
        stored = reference.replay.storage.get(torch.arange(len(reference.replay)))[K.desired_goal]
        torch.testing.assert_close(stored[-2:], chosen.unsqueeze(1).expand_as(stored[-2:]))

        trainers.append(first := Trainer(cfg, tmp_path / "run"))  # built after: trainers share torch's RNG
        first.run_cycle(first.progress)  # one cycle, checkpoint, continue in a fresh trainer
        (tmp_path / "run").mkdir(exist_ok=True)
        first.save_checkpoint()
        first.close()
        trainers.append(Trainer(cfg, tmp_path / "run"))
        trainers[-1].resume_from(tmp_path / "run")
        assert without_timings(trainers[-1].train()) == without_timings(history)
    finally:
        for trainer in trainers:
            trainer.close()

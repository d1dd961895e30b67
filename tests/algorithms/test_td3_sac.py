"""TD3 and SAC backbones: their TD targets by hand, TD3's delay, SAC's two policies, checkpoints, runs."""

from __future__ import annotations

import copy
import io
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.config import compose_config
from vds_torchrl.envs.factory import make_env
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.modules.networks import make_actor
from vds_torchrl.modules.tanh_normal import make_tanh_normal_actor
from vds_torchrl.modules.twin import make_twin_critics
from vds_torchrl.objectives.sac import HERSACLoss
from vds_torchrl.objectives.td3 import HERTD3Loss
from vds_torchrl.trainers import Trainer

OBS, GOAL, ACT, MAX_U, GAMMA = 5, 3, 2, 2.0, 0.9  # return range [-10, 0]
LOW = -1.0 / (1.0 - GAMMA)
TINY = ["debug=smoke", "logger=none", "algo.hidden=16", "env.max_episode_steps=5", "curriculum.n_candidates=8"]


def _loss_batch(n: int = 8) -> TensorDict:
    """Normalised inputs as the agents hand them to the losses; rewards on both sides of the clip range."""
    reward = torch.tensor([-1.0, 0.0, 5.0, -100.0, -1.0, 0.0, -3.0, 0.5])[:n, None]
    return TensorDict(
        {
            K.normalized_input: torch.randn(n, OBS + GOAL),
            K.action: (torch.rand(n, ACT) * 2 - 1) * MAX_U,
            "next": {
                K.normalized_input: torch.randn(n, OBS + GOAL),
                K.reward: reward,
                K.done: torch.ones(n, 1, dtype=torch.bool),  # truncated: still bootstrapped
                K.terminated: torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def _perturb_online(loss, *names: str) -> None:
    """Move the online networks away from their (initial) target copies."""
    with torch.no_grad():
        for name in names:
            for p in getattr(loss, name).values(True, True):
                p.add_(0.3 * torch.randn_like(p))


def _q(critic, x, a):
    return critic.module(x, a).squeeze(-1)


def test_td3_target_is_the_clipped_twin_min_at_the_smoothed_target_action():
    torch.manual_seed(0)
    actor = make_actor(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    critics = make_twin_critics(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    targets = copy.deepcopy((actor, critics))  # the target copies start equal to the online networks
    loss = HERTD3Loss(actor, critics, gamma=GAMMA, max_action=MAX_U, policy_noise=0.2 * MAX_U, noise_clip=0.5 * MAX_U)
    _perturb_online(loss, "actor_network_params", "qvalue_network_params")
    data = _loss_batch()
    torch.manual_seed(1)
    _, meta = loss.value_loss(data.clone())
    torch.manual_seed(1)
    with torch.no_grad():
        x = data["next", K.normalized_input]
        noise = (torch.randn_like(data[K.action]) * 0.2 * MAX_U).clamp(-0.5 * MAX_U, 0.5 * MAX_U)
        a_next = (targets[0].module(x) + noise).clamp(-MAX_U, MAX_U)
        q1, q2 = (_q(c, x, a_next) for c in targets[1])
        expected = (data["next", K.reward].squeeze(-1) + GAMMA * torch.minimum(q1, q2)).clamp(LOW, 0.0)
    assert not torch.allclose(q1, q2)  # the twins differ, so the min matters
    torch.testing.assert_close(meta["target_value"], expected)
    assert meta["target_value"][2] == 0.0 and meta["target_value"][3] == LOW  # both clip ends hit
    # the actor loss: -Q_1 of the online critic at pi(s), plus the action penalty
    out = loss.actor_loss(data.clone())[0]
    pi = loss.actor_network(data.clone())[K.action]
    with loss.qvalue_network_params[0].to_module(loss.qvalue_network):
        q_online = loss.qvalue_network(data.clone().set(K.action, pi))[K.state_action_value].squeeze(-1)
    torch.testing.assert_close(out, -q_online.mean() + (pi / MAX_U).pow(2).mean())


def test_sac_target_is_the_clipped_soft_twin_min_of_a_sampled_next_action():
    torch.manual_seed(0)
    actor = make_tanh_normal_actor(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    critics = make_twin_critics(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    targets = copy.deepcopy(critics)
    loss = HERSACLoss(actor, critics, gamma=GAMMA, max_action=MAX_U, action_spec=actor.spec, alpha_init=0.5)
    assert loss.target_entropy.item() == -ACT  # torchrl's "auto"
    _perturb_online(loss, "qvalue_network_params")  # the target critics stay at the initial weights
    data = _loss_batch()
    torch.manual_seed(1)
    target = loss._compute_target_v2(data.clone())
    torch.manual_seed(1)
    with torch.no_grad():
        x = data["next", K.normalized_input]
        loc, scale = actor.module[0].module(x)
        u = torch.distributions.Normal(loc, scale).rsample()
        a_next = MAX_U * torch.tanh(u)
        log_tanh_jacobian = 2 * (math.log(2) - u - torch.nn.functional.softplus(-2 * u))
        log_prob = (torch.distributions.Normal(loc, scale).log_prob(u) - log_tanh_jacobian - math.log(MAX_U)).sum(-1)
        q1, q2 = (_q(c, x, a_next) for c in targets)
        soft = torch.minimum(q1, q2) - 0.5 * log_prob
        expected = (data["next", K.reward].squeeze(-1) + GAMMA * soft).clamp(LOW, 0.0)
    assert (log_prob.abs() > 0.1).any()  # the entropy term is not negligible here
    torch.testing.assert_close(target, expected, rtol=1e-5, atol=1e-5)
    out = loss(data.clone())
    assert set(out.keys()) >= {"loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy", "pred_value"}


def _agent(algo: str, seed: int = 0, *overrides: str):
    cfg = compose_config([f"algo={algo}", "algo.hidden=16", "algo.layers=2", *overrides])
    env = make_env("vds_torchrl/MazeA-v0", num_envs=1)
    torch.manual_seed(seed)
    agent = ALGORITHMS[cfg.algo.name].agent_class().from_config(cfg.algo, env, 0.98, torch.device("cpu"))
    env.close()
    return agent


def _replay_batch(seed: int, n: int = 32) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=g) * 2 - 1  # noqa: E731
    return TensorDict(
        {
            K.observation: r(n, 2),
            K.desired_goal: r(n, 2),
            K.action: r(n, 2),
            "next": {
                K.observation: r(n, 2),
                K.desired_goal: r(n, 2),
                K.reward: -(torch.rand(n, 1, generator=g) < 0.5).float(),
                K.done: torch.zeros(n, 1, dtype=torch.bool),
                K.terminated: torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def _flat(params) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in params.values(True, True)])


def test_td3_steps_the_actor_every_policy_delay_updates_and_targets_only_through_the_updater():
    agent = _agent("td3_her", 0, "algo.policy_delay=3")
    loss, actor_turns, losses = agent.loss, [], []
    for i in range(7):
        actor, critic = _flat(loss.actor_network_params), _flat(loss.qvalue_network_params)
        targets = _flat(loss.target_actor_network_params), _flat(loss.target_qvalue_network_params)
        losses.append(agent.update(_replay_batch(i))["loss_actor"].item())
        actor_turns.append(not torch.equal(actor, _flat(loss.actor_network_params)))
        assert not torch.equal(critic, _flat(loss.qvalue_network_params))  # every update steps the critics
        assert torch.equal(targets[0], _flat(loss.target_actor_network_params))
        assert torch.equal(targets[1], _flat(loss.target_qvalue_network_params))
    assert actor_turns == [True, False, False, True, False, False, True]
    assert losses[1] == losses[2] == losses[0] and losses[4] == losses[5] == losses[3] != losses[0]
    before = _flat(loss.target_actor_network_params), _flat(loss.target_qvalue_network_params)
    agent.target_updater.step()
    assert not torch.equal(before[0], _flat(loss.target_actor_network_params))
    assert not torch.equal(before[1], _flat(loss.target_qvalue_network_params))


def _obs_goal(n: int = 16):
    torch.manual_seed(3)
    return torch.rand(n, 2) * 2 - 1, torch.rand(n, 2) * 2 - 1


def test_sac_policy_is_deterministic_explore_policy_samples_and_value_uses_the_deterministic_action():
    agent = _agent("sac_her")
    for _ in range(3):
        agent.update(_replay_batch(0))
    obs, goal = _obs_goal()

    def act(policy):
        return policy(TensorDict({K.observation: obs, K.desired_goal: goal}, [obs.shape[0]]))

    with set_exploration_type(ExplorationType.RANDOM):  # as torchrl's collector calls it
        td = act(agent.policy)
        a1, a2 = td[K.action], act(agent.policy)[K.action]
    torch.testing.assert_close(a1, a2, rtol=0, atol=0)
    torch.testing.assert_close(a1, agent.loss.max_u * torch.tanh(td["loc"]))  # the tanh-Normal's deterministic action
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        s1, s2 = act(agent.explore_policy)[K.action], act(agent.explore_policy)[K.action]
    assert not torch.allclose(s1, s2) and not torch.allclose(s1, a1)
    # value(): the min of the twin online critics at the deterministic action
    x = td[K.normalized_input]
    qs = []
    for i in range(2):
        with agent.loss.qvalue_network_params[i].to_module(agent.loss.qvalue_network):
            qs.append(agent.loss.qvalue_network.module(x, a1).squeeze(-1))
    torch.testing.assert_close(agent.value(obs, goal), torch.minimum(*qs))
    with agent.loss.qvalue_network_params[0].to_module(agent.loss.qvalue_network):
        assert not torch.allclose(agent.loss.qvalue_network.module(x, s1).squeeze(-1), qs[0])


@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_state_dict_round_trip_continues_identically(algo):
    agent = _agent(algo, 0)
    for i in range(3):  # TD3: an odd count, so the actor's turn must survive the round trip
        agent.update(_replay_batch(i))
        agent.update_normalizer(*_obs_goal())
    agent.target_updater.step()
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    other = _agent(algo, 1)  # different initial weights
    other.load_state_dict(torch.load(buf, weights_only=True))
    for i in range(3, 6):
        torch.manual_seed(i)
        expected = agent.update(_replay_batch(i))
        torch.manual_seed(i)
        got = other.update(_replay_batch(i))
        assert (got == expected).all()
    agent.target_updater.step()
    other.target_updater.step()
    state, other_state = agent.loss.state_dict(), other.loss.state_dict()  # networks, targets, temperature
    assert len(state) > 4 and state.keys() == other_state.keys()
    assert all(torch.equal(state[k], other_state[k]) for k in state)
    obs, goal = _obs_goal()
    torch.testing.assert_close(other.value(obs, goal), agent.value(obs, goal), rtol=0, atol=0)


def _trainer(run_dir, algo, curriculum, *extra):
    overrides = [*TINY, "env=maze_a", f"algo={algo}", f"curriculum={curriculum}", "seed=5", "trainer.n_epochs=2"]
    return Trainer(compose_config([*overrides, *extra]), run_dir, callbacks=[])


@pytest.mark.parametrize("curriculum", ["vds", "mega"])
@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_two_epoch_smoke_run(tmp_path, algo, curriculum):
    trainer = _trainer(tmp_path, algo, curriculum, "trainer.checkpoint_every=0")
    history = trainer.train()
    trainer.close()
    assert len(history) == 2
    for metrics in history:
        for key in ("train/loss_critic", "train/loss_actor", "train/q_mean", "eval/success_rate"):
            assert math.isfinite(metrics[key]), key


@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_run_resumes_exactly_mid_epoch(tmp_path, algo, without_timings):
    reference = _trainer(tmp_path / "ref", algo, "vds")
    expected = without_timings(reference.train())
    reference.close()
    first = _trainer(tmp_path / "run", algo, "vds")
    first.run_cycle(first.progress)  # stop after one cycle of epoch 1 ...
    (tmp_path / "run").mkdir(exist_ok=True)
    first.save_checkpoint()
    first.close()
    resumed = _trainer(tmp_path / "run", algo, "vds")
    resumed.resume_from(tmp_path / "run")  # ... and continue from the checkpoint alone
    assert without_timings(resumed.train()) == expected
    resumed.close()


@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_checkpoint_config_keeps_the_algorithms_own_fields(tmp_path, algo):
    """vds-train resume= and vds-eval read the saved config through its algorithm's schema."""
    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers import Trainer
    from vds_torchrl.trainers.checkpoint import checkpoint_config, load_checkpoint

    cfg = compose_config(["debug=smoke", "logger=none", "algo.hidden=16", "env=maze_a", f"algo={algo}"])
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    trainer.train()
    trainer.save_checkpoint()
    restored = checkpoint_config(load_checkpoint(tmp_path / "checkpoint.pt"), tmp_path)
    assert restored.algo == cfg.algo
    trainer.close()


@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_fetch_reach_learns_with_every_backbone(fetch_reach_default_run, algo):
    """The default FetchReach run (5 epochs of 10 cycles, Baselines schedule) with TD3+HER and with
    SAC+HER reaches a policy that meets >= 0.9 of 100 evaluation goals within that budget (the issue's
    criterion; scored after every epoch, the run stops there: SAC's batch of 1000 makes its whole run
    the suite's slowest test, ~210 s). DDPG+HER's test asks more: that the last epoch's policy does.

    Measured eval success per epoch (20 episodes): td3_her seed 0: 0.75 1.00 0.95 0.85 1.00. sac_her's
    alpha_init was chosen on seeds 0-2 (docs/results/backbones): 0.1 gives 0.85 1.00 1.00 1.00 1.00 /
    0.60 0.95 1.00 ... / 0.80 1.00 0.90 1.00 ...; 0.01 gives 0.20 0.90 0.80 0.95 0.90 / 0.40 1.00 ... /
    0.85 0.95 1.00 ...; torchrl's 1.0 stayed at 0.05 for 3 epochs and reached 0.95 only at epoch 9.
    """
    success, history = fetch_reach_default_run([f"algo={algo}", "seed=0"], until=0.9)
    assert success >= 0.9, (algo, success, [h["eval/success_rate"] for h in history])

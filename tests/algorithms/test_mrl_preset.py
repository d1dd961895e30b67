"""``algo=ddpg_her_mrl`` (SPEC section 8) and its opt-in knobs: LayerNorm nets, a target update
every N agent updates, HER "actual" relabelling, warm-up and initial random actions.

Statistical checks use fixed seeds; their tolerances are over 5 standard deviations.
"""

from __future__ import annotations

import pytest
import torch
from scipy import stats
from tensordict import TensorDict
from torch import nn

from vds_torchrl.config import compose_config
from vds_torchrl.envs.families import DistanceThresholdFamily
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS as K
from vds_torchrl.modules.exploration import RandomActionPhase
from vds_torchrl.modules.networks import make_actor, make_critic
from vds_torchrl.replay.her import ACTUAL_KEY, RELABELLED_KEY, EpisodeReplayBuffer
from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.builders import actual_probability, relabel_probability
from vds_torchrl.validation import validate_config

T = 5
TINY = [
    "algo=ddpg_her_mrl",
    "debug=smoke",
    "logger=none",
    "env=maze_a",
    "algo.hidden=16",
    f"env.max_episode_steps={T}",
    "seed=3",
]


def _trainer(run_dir, *extra) -> Trainer:
    return Trainer(compose_config([*TINY, *extra]), run_dir, callbacks=[])


def _nets(agent) -> dict:
    """Online and target actor/critic parameters (not the normaliser, which learns during warm-up too)."""
    return {k: v.clone() for k, v in agent.loss.state_dict().items()}


def _targets(agent) -> dict:
    return {k: v.clone() for k, v in agent.loss.state_dict().items() if k.startswith("target_")}


# ---------------------------------------------------------------------- 1. LayerNorm
@pytest.mark.parametrize("make", [make_actor, make_critic])
def test_layer_norm_sits_after_each_hidden_linear_before_its_relu(make):
    plain = list(make(5, 3, 2, 1.0, hidden=16, layers=3).module.mlp)
    normed = list(make(5, 3, 2, 1.0, hidden=16, layers=3, layer_norm=True).module.mlp)
    assert not any(isinstance(m, nn.LayerNorm) for m in plain)
    kinds = [type(m) for m in normed]
    assert kinds == [nn.Linear, nn.LayerNorm, nn.ReLU] * 3 + [nn.Linear]  # mrl's FCBody, then the head
    assert all(m.normalized_shape == (16,) for m in normed if isinstance(m, nn.LayerNorm))


@pytest.mark.parametrize("make", [make_actor, make_critic])
def test_gelu_and_orthogonal_init_are_mrls_layer_init(make):
    """mrl's FCBody default GELU; ``layer_init``: orthogonal weights, zero biases, the output layer x 0.1."""
    net = make(5, 3, 2, 1.0, hidden=16, layers=3, layer_norm=True, activation="gelu", init="orthogonal").module.mlp
    assert any(isinstance(m, nn.GELU) for m in net) and not any(isinstance(m, nn.ReLU) for m in net)
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        w = layer.weight.detach()
        gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w  # orthonormal rows or columns
        scale = 0.1 if i == len(linears) - 1 else 1.0
        assert torch.allclose(gram, scale**2 * torch.eye(gram.shape[0]), atol=1e-5), i
        assert (layer.bias == 0).all()
    default = make(5, 3, 2, 1.0, hidden=16, layers=3).module.mlp  # Baselines: ReLU, Glorot (not orthogonal)
    w = [m for m in default if isinstance(m, nn.Linear)][1].weight.detach()
    assert any(isinstance(m, nn.ReLU) for m in default) and not torch.allclose(w @ w.T, torch.eye(16), atol=0.1)


def test_the_preset_agent_has_layer_norm_nets_and_the_default_has_not(tmp_path):
    for overrides, want in ((["algo.hidden=16"], False), (["algo=ddpg_her_mrl", "algo.hidden=16"], True)):
        from vds_torchrl.algorithms.ddpg import DDPGAgent
        from vds_torchrl.envs.factory import make_env

        cfg = compose_config(["env=maze_a", *overrides])
        agent = DDPGAgent.from_config(cfg.algo, make_env(cfg.env.id, num_envs=2, seed=0), 0.98, torch.device("cpu"))
        for net in (agent.actor, agent.critic):
            assert any(isinstance(m, nn.LayerNorm) for m in net.modules()) == want
        keys = agent.loss.state_dict().keys()  # LayerNorm at index 1: the targets carry its parameters too
        for name in ("target_actor_network_params", "target_value_network_params"):
            assert (f"{name}.module.mlp.1.weight" in keys) == want


# ---------------------------------------------------------------------- 2. target updates every N updates
def test_targets_move_exactly_after_every_nth_update_and_not_at_cycle_end(tmp_path):
    trainer = _trainer(tmp_path, "algo.target_update_every=3", "algo.warmup_steps=0", "algo.n_batches=4")
    agent = trainer.agent
    steps = []
    step = agent.target_updater.step
    agent.target_updater.step = lambda: steps.append(agent.updates) or step()
    trainer.run_cycle()  # 4 updates: one target update after the 3rd, none at cycle end
    assert agent.updates == 4 and steps == [3]
    for n in range(5, 10):
        before = _targets(agent)
        agent.update(trainer.replay.sample())
        after = _targets(agent)
        changed = any(not torch.equal(before[k], after[k]) for k in before)
        assert changed == (n % 3 == 0), n
        if n % 3 == 0:  # polyak 0.95 towards the online weights after this update
            now = _nets(agent)
            key = next(k for k in after if k.startswith("target_value"))
            torch.testing.assert_close(after[key], 0.95 * before[key] + 0.05 * now[key.replace("target_", "", 1)])
    assert steps == [3, 6, 9]
    # the counter is checkpointed; a checkpoint without it (earlier versions) loads as 0
    state = agent.state_dict()
    assert int(state["ddpg"]["updates"]) == 9
    state.pop("ddpg")
    agent.load_state_dict(state)
    assert agent.updates == 0
    trainer.close()


def test_default_schedule_is_one_target_update_per_cycle(tmp_path):
    cfg = compose_config(["debug=smoke", "logger=none", "env=maze_a", "algo.hidden=16"])
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    calls = []
    step = trainer.agent.target_updater.step
    trainer.agent.target_updater.step = lambda: calls.append(trainer.agent.updates) or step()
    trainer.run_cycle()
    trainer.run_cycle()
    assert calls == [2, 4]  # n_batches=2: once at each cycle's end
    trainer.close()


# ---------------------------------------------------------------------- 3. HER "actual" relabelling
def _episodes(n: int) -> TensorDict:
    """Episode e: observation[0] = e, ag_t = (0, t, 0), goal (0, e, 0): an actual goal of e' is met at t + 1 = e'."""
    ep = torch.arange(n, dtype=torch.float32).view(n, 1).expand(n, T + 1)
    frame = torch.arange(T + 1, dtype=torch.float32).view(1, T + 1).expand(n, T + 1)
    zero = torch.zeros_like(ep)
    return TensorDict(
        {
            "observation": torch.stack([ep, frame, zero, zero], -1),
            "achieved_goal": torch.stack([zero, frame, zero], -1),
            "desired_goal": torch.stack([zero, ep, zero], -1),
            "action": torch.randn(n, T + 1, 2),
            "is_success": torch.zeros(n, T + 1, 1, dtype=torch.bool),
        },
        batch_size=[n, T + 1],
    )


def test_future_warm_up_relabels_every_transition_with_a_future_goal_until_the_buffer_passes_it():
    """mrl's ``future_warm_up``: 100% future goals for the first transitions, then futureactual_2_2."""
    torch.manual_seed(0)
    family = DistanceThresholdFamily(3, 0.05)
    rb = EpisodeReplayBuffer(100 * T, T, family, relabel_probability=0.4, actual_probability=0.4, future_warm_up=20 * T)
    rb.extend(_episodes(10))
    for n_stored in (10, 20):  # 20 * T transitions: still the warm-up (mrl: env_steps > future_warm_up ends it)
        batch, info = rb.sample(4000, return_info=True)
        assert batch[RELABELLED_KEY].all() and not batch[ACTUAL_KEY].any(), n_stored
        assert torch.equal(batch["desired_goal"][:, 1].long(), info["index"][1][:, 2])  # ag at t'
        if n_stored == 10:
            rb.extend(_episodes(10))
    rb.extend(_episodes(1))  # 21 * T: the configured shares again
    batch = rb.sample(20_000)
    actual, relabelled = batch[ACTUAL_KEY], batch[RELABELLED_KEY]
    for mask, share in ((relabelled & ~actual, 0.4), (actual, 0.4), (~relabelled, 0.2)):
        assert abs(mask.double().mean().item() - share) < 0.02
    assert compose_config(["algo=ddpg_her_mrl"]).algo.her.future_warm_up == 25_000


def test_actual_relabelling_uses_stored_episodes_goals_in_mrls_shares():
    torch.manual_seed(0)
    family, n_episodes, n = DistanceThresholdFamily(3, 0.05), 40, 20_000
    rb = EpisodeReplayBuffer(100 * T, T, family, relabel_probability=0.4, actual_probability=0.4)
    rb.extend(_episodes(n_episodes))
    batch, info = rb.sample(n, return_info=True)
    episode, frames = info["index"]
    assert episode.shape == (n, 4) and (frames[:, 3] == 0).all()
    own = batch["observation"][:, 0].long()
    assert torch.equal(own, episode[:, 0])
    actual, relabelled = batch[ACTUAL_KEY], batch[RELABELLED_KEY]
    future = relabelled & ~actual
    # futureactual_2_2: 2/5 future, 2/5 actual, 1/5 original (sd of a share ~0.0035)
    for mask, share in ((future, 0.4), (actual, 0.4), (~relabelled, 0.2)):
        assert abs(mask.double().mean().item() - share) < 0.02
    goal = batch["desired_goal"]
    # actual: the desired goal of the drawn stored episode; uniform over the 40, own episode ~1/40
    other = episode[actual, 3]
    assert torch.equal(goal[actual, 1].long(), other)
    counts = torch.bincount(other, minlength=n_episodes)
    assert counts.shape == (n_episodes,) and counts.min() > 100 and counts.max() < 300  # mean 200, sd ~14
    assert (other == own[actual]).double().mean() < 0.05
    # future: ag of the own episode at t' > t; original: the own goal
    assert torch.equal(goal[future, 1].long(), frames[future, 2])
    assert torch.equal(goal[~relabelled, 1].long(), own[~relabelled])
    # rewards: the family's reward of (ag_{t+1}, goal); actual goals are met at t + 1 = e', so both values occur
    reward = batch["next", "reward"].squeeze(-1)
    torch.testing.assert_close(reward, family.reward(batch["next", "achieved_goal"], goal), rtol=0, atol=0)
    met = frames[actual, 0] + 1 == other
    assert torch.equal(reward[actual] == 0, met) and met.sum() > 50 and (~met).sum() > 50


def test_without_actual_k_the_index_and_batch_keys_are_unchanged():
    rb = EpisodeReplayBuffer(100 * T, T, DistanceThresholdFamily(3, 0.05), relabel_probability=0.8)
    rb.extend(_episodes(8))
    batch, info = rb.sample(64, return_info=True)
    assert info["index"][0].shape == (64, 3) and ACTUAL_KEY not in batch.keys()


@pytest.mark.filterwarnings("ignore:Got conflicting batch_sizes")
def test_actual_relabelling_in_a_run_rewards_match_the_family(tmp_path):
    trainer = _trainer(tmp_path, "algo.warmup_steps=0", "algo.her.future_warm_up=0")  # the 2:2:1 split from the start
    for _ in range(3):
        trainer.run_cycle()
    torch.manual_seed(1)
    batch = trainer.replay.sample(4000)
    family = trainer.base_env.family
    torch.testing.assert_close(
        batch["next", K.reward].squeeze(-1),
        family.reward(batch["next", K.achieved_goal], batch[K.desired_goal]),
        rtol=0,
        atol=0,
        check_dtype=False,
    )
    actual = batch[ACTUAL_KEY]
    assert abs(actual.double().mean().item() - 0.4) < 0.04
    stored = trainer.replay._storage._storage[: len(trainer.replay)].get(K.desired_goal)[:, 0]  # one goal per episode
    hits = (batch[K.desired_goal][actual].unsqueeze(1) == stored.unsqueeze(0)).all(-1).any(-1)
    assert hits.all()  # every actual goal is a stored episode's desired goal
    trainer.close()


# ---------------------------------------------------------------------- 4. warm-up and random actions
def test_no_updates_before_warmup_then_updates(tmp_path):
    trainer = _trainer(tmp_path, "algo.warmup_steps=25", "algo.target_update_every=0")  # 10 env steps per cycle
    start = _nets(trainer.agent)
    for cycle in (1, 2):
        trainer.run_cycle()
        assert trainer.env_steps == 10 * cycle and trainer.agent.updates == 0
        now = _nets(trainer.agent)
        assert all(torch.equal(start[k], now[k]) for k in start), cycle  # online nets and targets untouched
    trainer.run_cycle()  # 30 >= 25 env steps: updates and the cycle-end target update
    assert trainer.agent.updates == trainer.cfg.algo.n_batches
    now = _nets(trainer.agent)
    assert any(not torch.equal(start[k], now[k]) for k in start if k.startswith("target_"))
    trainer.close()


def test_random_steps_act_uniformly_then_the_policy_acts(tmp_path):
    # no exploration noise: outside the random phase the stored action is the deterministic policy's
    extra = ["env.num_envs=8", "algo.random_steps=80", "algo.exploration.random_eps=0", "algo.exploration.noise_eps=0"]
    trainer = _trainer(tmp_path, *extra)
    rollouts = [trainer.collect() for _ in range(3)]  # 40 steps each: the first two start before 80
    max_u = trainer.random_phase.max_action
    policy_actions = []
    for r in rollouts:
        td = trainer.agent.policy(r.select(K.observation, K.desired_goal).clone())
        policy_actions.append(td.get(K.action))
    assert torch.allclose(rollouts[2].get(K.action), policy_actions[2])
    random = torch.cat([rollouts[i].get(K.action) for i in (0, 1)])
    assert not torch.isclose(random, torch.cat(policy_actions[:2])).any()
    assert stats.kstest((random.reshape(-1) / max_u).numpy(), "uniform", args=(-1, 2)).pvalue > 1e-3
    trainer.close()


def test_random_action_phase_is_uniform_and_off_by_default():
    torch.manual_seed(0)
    phase = RandomActionPhase(2.0)
    td = TensorDict({K.action: torch.full((20_000, 3), 0.7)}, [20_000])
    assert torch.equal(phase(td.clone())[K.action], td[K.action])  # inactive: the action as it is
    phase.active = True
    u = phase(td.clone())[K.action]
    assert (u.abs() <= 2.0).all()
    assert stats.kstest((u.reshape(-1) / 2.0).numpy(), "uniform", args=(-1, 2)).pvalue > 1e-3


# ---------------------------------------------------------------------- 5. the preset
def test_the_preset_composes_validates_and_is_mrls():
    cfg = compose_config(["algo=ddpg_her_mrl", "env=fetch_push", "env.num_envs=8"])
    validate_config(cfg)
    a = cfg.algo
    assert (a.name, a.hidden, a.layers, a.layer_norm) == ("ddpg", 512, 3, True)
    assert (a.activation, a.init) == ("gelu", "orthogonal")
    assert (a.batch_size, a.buffer_size, a.gamma, a.polyak, a.target_update_every) == (2000, 2_500_000, 0.98, 0.95, 10)
    assert (a.action_l2, a.exploration.random_eps, a.exploration.noise_eps) == (0.01, 0.2, 0.1)
    assert (a.warmup_steps, a.random_steps, a.lr_actor, a.lr_critic) == (5000, 10000, 1e-3, 1e-3)
    # mrl optimises once every 2 env steps counted per env: 8 envs x T / 2 per cycle
    assert a.n_batches == cfg.env.num_envs * cfg.env.max_episode_steps // 2
    assert relabel_probability(a.her) == pytest.approx(0.4) and actual_probability(a.her) == pytest.approx(0.4)
    assert (a.normalizer.eps, a.normalizer.source) == (1e-4, "visited")  # mrl's sqrt(var + 1e-8), visited states
    # the fast preset keeps the normaliser its committed runs used; the Baselines defaults are unchanged
    f = compose_config(["algo=ddpg_her_fast"]).algo
    assert (f.hidden, f.batch_size, f.normalizer.eps, f.normalizer.source) == (256, 1000, 0.01, "her_samples")
    d = compose_config([]).algo
    assert (d.normalizer.eps, d.normalizer.source) == (0.01, "her_samples")
    assert (d.layer_norm, d.target_update_every, d.warmup_steps, d.random_steps, d.her.actual_k) == (False, 0, 0, 0, 0)
    assert (d.activation, d.init) == ("relu", "xavier")
    assert relabel_probability(d.her) == 0.8 and actual_probability(d.her) == 0.0


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["algo.her.actual_k=-1"], "algo.her.actual_k"),
        (["algo.warmup_steps=-1"], "algo.warmup_steps"),
        (["algo.random_steps=-5"], "algo.random_steps"),
        (["algo.target_update_every=-1"], "algo.target_update_every"),
        (["algo=td3_her", "algo.layer_norm=true"], "algo.layer_norm"),
        (["algo=sac_her", "algo.activation=gelu"], "algo.activation"),
        (["algo=td3_her", "algo.init=orthogonal"], "algo.init"),
        (["algo=sac_her", "algo.target_update_every=10"], "algo.target_update_every"),
    ],
)
def test_bad_settings_fail_in_one_line(overrides, key):
    with pytest.raises(ConfigError, match=key):
        validate_config(compose_config(overrides))


# ---------------------------------------------------------------------- 6. a run resumes exactly
def test_smoke_run_trains_and_resumes_exactly_mid_epoch(tmp_path, without_timings):
    # 3 cycles x 10 env steps per epoch; warm-up ends after cycle 1, random actions after cycle 3, and
    # a target update falls on the 3rd update (cycle 3), after the checkpoint at the end of cycle 2
    extra = ["trainer.n_epochs=2", "trainer.n_cycles=3", "algo.warmup_steps=15", "algo.random_steps=25"]
    extra += ["algo.target_update_every=3"]
    reference = _trainer(tmp_path / "ref", *extra)
    expected = without_timings(reference.train())
    assert reference.agent.updates == 5 * 2 and reference.env_steps == 60
    assert all(k in expected[0] for k in ("train/loss_critic", "train/loss_actor", "eval/success_rate"))
    reference.close()
    first = _trainer(tmp_path / "run", *extra)
    first.run_cycle(first.progress)
    first.run_cycle(first.progress)  # stop mid-epoch 1: 2 updates done, the target update at the 3rd pending
    (tmp_path / "run").mkdir(exist_ok=True)
    first.save_checkpoint()
    first.close()
    resumed = _trainer(tmp_path / "run", *extra)
    resumed.resume_from(tmp_path / "run")
    assert resumed.agent.updates == 2 and resumed.env_steps == 20
    assert without_timings(resumed.train()) == expected
    resumed.close()


# ---------------------------------------------------------------------- normaliser source
@pytest.mark.parametrize("source", ["visited", "her_samples"])
def test_normalizer_learns_from_visited_states_or_from_her_samples(tmp_path, source):
    """``visited`` (mrl): after the first cycle the statistics are exactly those of the observations and
    desired goals the envs visited; ``her_samples`` (Baselines): of HER samples, whose goals include
    relabelled achieved goals, so the goal mean moves away from the visited desired goals'."""
    t = _trainer(tmp_path, f"algo.normalizer.source={source}", "algo.normalizer.eps=1e-4")
    rollout = t.collect()
    t.store(rollout)
    norm = t.agent.normalizer.module
    for key, running in ((K.observation, norm.obs), (K.desired_goal, norm.goal)):
        visited = rollout.get(key).reshape(-1, running.mean.shape[-1]).double()
        close = torch.allclose(running.mean.double(), visited.mean(0), atol=1e-6)
        if source == "visited":
            assert close and running.count.item() == visited.shape[0], key
            torch.testing.assert_close(
                running.std.double(), visited.std(0, correction=0).clamp_min(1e-4), atol=1e-5, rtol=0
            )
        elif key == K.desired_goal:
            assert not close
    t.close()

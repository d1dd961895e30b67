"""Baselines-HER loss details on top of torchrl's DDPGLoss."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import DDPGLoss

from vds_torchrl.modules.networks import make_actor, make_critic
from vds_torchrl.objectives.ddpg import HERDDPGLoss
from vds_torchrl.trainers import Trainer

OBS, GOAL, ACT, MAX_U, GAMMA = 6, 3, 4, 2.0, 0.98


def make_loss(action_l2: float = 1.0, clip_return: bool = True) -> HERDDPGLoss:
    torch.manual_seed(0)
    actor = make_actor(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    critic = make_critic(OBS, GOAL, ACT, MAX_U, hidden=16, layers=2)
    return HERDDPGLoss(actor, critic, gamma=GAMMA, max_action=MAX_U, action_l2=action_l2, clip_return=clip_return)


def batch(n: int = 64, reward: float = -1.0) -> TensorDict:
    x = torch.randn(n, OBS + GOAL)
    return TensorDict(
        {
            "normalized_obs_goal": x,
            "action": torch.rand(n, ACT) * 2 * MAX_U - MAX_U,
            "next": {
                "normalized_obs_goal": torch.randn(n, OBS + GOAL),
                "reward": torch.full((n, 1), reward),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def test_is_a_torchrl_ddpg_loss_with_targets():
    loss = make_loss()
    assert isinstance(loss, DDPGLoss)
    assert loss.delay_actor and loss.delay_value
    assert hasattr(loss, "target_actor_network_params") and hasattr(loss, "target_value_network_params")


def test_action_l2_term():
    data = batch()
    with_l2 = make_loss(action_l2=1.0)
    without = make_loss(action_l2=0.0)
    pi = with_l2.actor_network(data.clone())["action"]
    expected = (pi / MAX_U).pow(2).mean()
    diff = with_l2(data.clone())["loss_actor"] - without(data.clone())["loss_actor"]
    torch.testing.assert_close(diff, expected)
    assert expected > 0


@pytest.mark.parametrize("reward", [5.0, -500.0])
def test_td_target_clipped_to_return_range(reward):
    out = make_loss()(batch(reward=reward))
    target = out["target_value"]
    assert target.max() <= 0.0 and target.min() >= -1.0 / (1.0 - GAMMA)
    assert torch.allclose(target, torch.full_like(target, 0.0 if reward > 0 else -1.0 / (1.0 - GAMMA)))


def test_unclipped_target_when_disabled():
    out = make_loss(clip_return=False)(batch(reward=5.0))
    assert out["target_value"].min() > 0.0


def test_target_uses_target_networks_and_gamma():
    loss = make_loss()
    data = batch(reward=-10.0)  # keeps the target well inside the clip range [-50, 0]
    # shift the target critic's output bias: the TD target must move by gamma times the shift
    before = loss(data.clone())["target_value"]
    bias = [p for name, p in loss.target_value_network_params.items(True, True) if name[-1] == "bias"][-1]
    bias.data += 0.1
    after = loss(data.clone())["target_value"]
    torch.testing.assert_close(after - before, torch.full_like(before, GAMMA * 0.1), rtol=1e-4, atol=1e-5)


def perturb(params, generator: torch.Generator) -> None:
    for p in params.values(True, True):
        p.data += torch.randn(p.shape, generator=generator)


def assert_polyak(loss, targets_before: dict, polyak: float) -> None:
    """Each target copy moved to ``polyak * target + (1 - polyak) * online``, key for key."""
    for name in ("actor_network", "value_network"):
        online, target = getattr(loss, f"{name}_params"), getattr(loss, f"target_{name}_params")
        before = targets_before[name]
        names = sorted(online.keys(True, True))
        assert names and sorted(target.keys(True, True)) == names == sorted(before.keys(True, True)), name
        for key in names:
            expected = polyak * before[key] + (1.0 - polyak) * online[key]
            torch.testing.assert_close(target[key], expected, msg=lambda m, n=name, k=key: f"{n} {k}: {m}")
            assert not torch.equal(target[key], before[key])  # the step did move it


@pytest.mark.parametrize("via", ["target_updater", "cycle"])
def test_polyak_update(compose, tiny, tmp_path, via):
    """The trainer's own target updater averages actor AND critic targets with ``algo.polyak``;
    the loop steps it once per cycle, after the cycle's updates."""
    polyak = 0.8  # not the default, so the value must come from the config
    trainer = Trainer(compose([*tiny, "env=maze_a", f"algo.polyak={polyak}"]), tmp_path, callbacks=[])
    loss, gen = trainer.agent.loss, torch.Generator().manual_seed(0)
    # online and target apart (they start equal), so an update in either direction shows
    for name in ("actor_network", "value_network"):
        perturb(getattr(loss, f"{name}_params"), gen)
        perturb(getattr(loss, f"target_{name}_params"), gen)
    targets_before = {
        name: getattr(loss, f"target_{name}_params").clone() for name in ("actor_network", "value_network")
    }
    if via == "target_updater":
        trainer.agent.target_updater.step()
    else:
        trainer.run_cycle()  # collect, store, n_batches updates, curriculum, one target update
        assert trainer.progress.cycle == 1
    assert_polyak(loss, targets_before, polyak)


def grads_of(loss: HERDDPGLoss, out) -> dict[str, torch.Tensor]:
    loss.zero_grad(set_to_none=True)
    (out["loss_value"] + out["loss_actor"]).backward()
    return {name: p.grad.clone() for name, p in loss.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("clip_return", [True, False])
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_forward_equals_torchrl_path_bit_for_bit(clip_return, precision):
    """The direct-call forward gives torchrl's DDPGLoss.forward losses, metadata and gradients exactly,
    with terminal transitions (no bootstrap) among the samples and targets moved off the online nets."""
    loss = make_loss(clip_return=clip_return)
    gen = torch.Generator().manual_seed(1)
    for p in loss.target_actor_network_params.values(True, True):
        p.data += 0.1 * torch.randn(p.shape, generator=gen)
    for p in loss.target_value_network_params.values(True, True):
        p.data += 0.1 * torch.randn(p.shape, generator=gen)
    data = batch(reward=-3.0)
    data["next", "terminated"][::3] = True
    data["next", "done"][::3] = True
    data["next", "reward"] = -torch.rand(64, 1, generator=gen) * 60.0  # some targets beyond the clip range
    autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")
    with autocast:
        fast = loss(data.clone())
    fast_grads = grads_of(loss, fast)
    with autocast:
        ref = DDPGLoss.forward(loss, data.clone())  # torchrl's path (our loss_actor and clipped estimator)
    ref_grads = grads_of(loss, ref)
    for key in ("loss_value", "loss_actor", "pred_value", "target_value", "td_error"):
        assert torch.equal(fast[key], ref[key]), key
    assert fast_grads.keys() == ref_grads.keys() and len(fast_grads) == len(list(loss.parameters()))
    for name in fast_grads:
        assert torch.equal(fast_grads[name], ref_grads[name]), name
    terminal = data["next", "terminated"].squeeze(-1)
    torch.testing.assert_close(
        fast["target_value"][terminal],
        data["next", "reward"]
        .squeeze(-1)[terminal]
        .clamp(*((-1.0 / (1.0 - GAMMA), 0.0) if clip_return else (-float("inf"), float("inf")))),
    )


def test_forward_follows_moved_parameters():
    """After an optimiser step, a target update and ``load_state_dict`` the forward still reads the
    loss's live parameter sets (its cached views share their storage)."""
    loss = make_loss()
    data = batch(reward=-3.0)
    loss(data.clone())  # builds the cached views
    opt = torch.optim.Adam(loss.parameters(), lr=0.05)
    out = loss(data.clone())
    (out["loss_value"] + out["loss_actor"]).backward()
    opt.step()
    for p in loss.target_value_network_params.values(True, True):
        p.data.mul_(0.5)
    state = make_loss(action_l2=1.0).state_dict()
    for _ in range(2):
        fast, ref = loss(data.clone()), DDPGLoss.forward(loss, data.clone())
        for key in ("loss_value", "loss_actor", "target_value"):
            assert torch.equal(fast[key], ref[key]), key
        loss.load_state_dict(state)


def test_forward_after_the_loss_is_cast():
    """``loss.double()`` (any ``_apply``: ``.to(device)``, casts) replaces the parameter tensors; the
    forward's network views are rebuilt on the new ones and still match torchrl's path."""
    loss = make_loss()
    loss(batch())  # views of the fp32 tensors
    loss.double()
    data = batch().apply(lambda t: t.double() if t.is_floating_point() else t)
    fast, ref = loss(data.clone()), DDPGLoss.forward(loss, data.clone())
    assert fast["loss_value"].dtype == torch.float64
    for key in ("loss_value", "loss_actor", "target_value"):  # close, not equal: torchrl's gamma stays fp32
        torch.testing.assert_close(fast[key], ref[key], msg=key)


def test_building_the_loss_does_not_warn_of_a_missing_target_updater(monkeypatch):
    """The loss binds its target parameter sets at construction, before the agent attaches SoftUpdate:
    torchrl's "no target network updater" warning (on every vds-train start) would be a false alarm."""
    import warnings

    import torchrl.objectives.common as common
    from torchrl.objectives import SoftUpdate

    monkeypatch.setattr(common, "rl_warnings", lambda: True)  # the suite runs with RL_WARNINGS=0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SoftUpdate(make_loss(), eps=0.95)
    assert not [w for w in caught if "target network updater" in str(w.message)]

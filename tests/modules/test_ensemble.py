"""The VDS value ensemble: independent members, one vectorised forward, own normalisers and targets."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.utils._python_dispatch import TorchDispatchMode
from torchrl.objectives import SoftUpdate

from vds_torchrl.modules.ensemble import EnsembleQFunction
from vds_torchrl.modules.networks import QNet
from vds_torchrl.modules.normalizer import RunningNormalizer
from vds_torchrl.objectives.ensemble import EnsembleTDLoss

OBS, GOAL, ACT, K = 5, 3, 2, 4


def target_updater(e: EnsembleQFunction, polyak: float) -> SoftUpdate:
    """The curriculum's target update: torchrl's ``SoftUpdate`` over the ensemble TD loss.

    Built when the ensemble is (as the curriculum builds it): ``SoftUpdate`` copies the online
    parameters into the targets when it is constructed.
    """
    return SoftUpdate(EnsembleTDLoss(e, policy=None, gamma=0.98), eps=polyak)


def make_ensemble(k: int = K, **kw) -> EnsembleQFunction:
    torch.manual_seed(0)
    return EnsembleQFunction(OBS, GOAL, ACT, max_action=2.0, num_members=k, hidden=16, layers=2, **kw)


def fit_normalizer(e: EnsembleQFunction) -> tuple[torch.Tensor, torch.Tensor]:
    """Give every member different statistics (member e sees data shifted by e)."""
    shift = torch.arange(K, dtype=torch.float32).view(K, 1, 1)
    obs = torch.randn(K, 64, OBS) * (1 + shift) + shift
    goal = torch.randn(K, 64, GOAL) - shift
    e.normalizer.update(obs, goal)
    return obs, goal


def test_members_have_different_parameters() -> None:
    e = make_ensemble()
    assert e.params.batch_size == torch.Size([K])
    # weights are drawn per member; biases start at 0 for all (Baselines' initialisation)
    for key, p in e.params.items(True, True):
        if key[-1] != "weight":
            continue
        flat = p.detach().reshape(K, -1)
        for i in range(K):
            for j in range(i + 1, K):
                assert not torch.equal(flat[i], flat[j]), f"members {i} and {j} share {key}"


def test_member_architecture_is_the_critics() -> None:
    e = make_ensemble()
    ref = QNet(OBS + GOAL, ACT, 16, 2, 2.0)
    member = e.member(0)
    assert [(n, p.shape) for n, p in member.named_parameters()] == [(n, p.shape) for n, p in ref.named_parameters()]
    # the online parameters are the only trainable ones: targets and normaliser stats are buffers
    assert sum(p.numel() for p in e.parameters()) == K * sum(p.numel() for p in ref.parameters())


def loop_reference(e: EnsembleQFunction, obs, goal, action, per_member: bool, target: bool = False) -> torch.Tensor:
    """Per-member Python loop with standalone nets and standalone normalisers."""
    outs = []
    for i in range(K):
        o, g, a = (obs[i], goal[i], action[i]) if per_member else (obs, goal, action)
        norm_o = RunningNormalizer(OBS, e.normalizer.obs.eps, e.normalizer.obs.clip)
        norm_g = RunningNormalizer(GOAL, e.normalizer.goal.eps, e.normalizer.goal.clip)
        norm_o.mean.copy_(e.normalizer.obs.mean[i])
        norm_o.std.copy_(e.normalizer.obs.std[i])
        norm_g.mean.copy_(e.normalizer.goal.mean[i])
        norm_g.std.copy_(e.normalizer.goal.std[i])
        x = torch.cat([norm_o(o.clamp(-200, 200)), norm_g(g.clamp(-200, 200))], -1)
        outs.append(e.member(i, target=target)(x, a))
    return torch.stack(outs)


@pytest.mark.parametrize("vmapped", [False, True])
@pytest.mark.parametrize("per_member", [False, True])
def test_vectorised_forward_equals_member_loop(per_member: bool, vmapped: bool) -> None:
    e = make_ensemble()
    if vmapped:
        e._linear_keys = None
    fit_normalizer(e)
    lead = (K,) if per_member else ()
    obs, goal = torch.randn(*lead, 7, 3, OBS) * 3, torch.randn(*lead, 7, 3, GOAL)
    action = torch.rand(*lead, 7, 3, ACT) * 4 - 2
    with torch.no_grad():
        q = e(obs, goal, action, per_member=per_member)
        ref = loop_reference(e, obs, goal, action, per_member)
    assert q.shape == (K, 7, 3, 1)
    torch.testing.assert_close(q, ref, rtol=1e-5, atol=1e-5)


class _MatmulCalls(TorchDispatchMode):
    """Counts the matrix products (any aten mm/bmm/addmm/baddbmm) that run inside it."""

    def __init__(self) -> None:
        super().__init__()
        self.calls, self.adds = 0, 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func._overloadpacket.__name__
        self.calls += name in ("mm", "bmm", "addmm", "baddbmm")
        self.adds += name in ("add", "add_")
        return func(*args, **(kwargs or {}))


@pytest.mark.parametrize("vmapped", [False, True])
def test_forward_is_one_call_not_a_member_loop(vmapped: bool) -> None:
    e = make_ensemble()
    if vmapped:  # the path of a member net that is not a plain Linear/ReLU stack
        e._linear_keys = None
    with _MatmulCalls() as counter, torch.no_grad():
        e(torch.randn(10, OBS), torch.randn(10, GOAL), torch.randn(10, ACT))
    # one batched product per layer for all K members (a member loop would run K per layer)
    assert counter.calls == sum(isinstance(m, nn.Linear) for m in e.member(0).modules())
    if not vmapped:  # the stacked path adds each bias inside its product (vmap adds it apart: slower)
        assert counter.adds == 0


def test_member_normalizers_are_independent() -> None:
    e = make_ensemble()
    obs, goal = fit_normalizer(e)
    for i in range(K):
        ref = RunningNormalizer(OBS, 0.01, 5.0)
        ref.update(obs[i])
        torch.testing.assert_close(e.normalizer.obs.mean[i], ref.mean)
        torch.testing.assert_close(e.normalizer.obs.std[i], ref.std)
    assert not torch.allclose(e.normalizer.obs.mean[0], e.normalizer.obs.mean[1])
    with pytest.raises(ValueError, match="member dim"):
        e.normalizer.obs.update(torch.randn(K + 1, 3, OBS))


def test_stacked_normalizer_eps_and_clip() -> None:
    n = RunningNormalizer(1, eps=0.5, clip=1.0, num_members=2)
    n.update(torch.ones(2, 10, 1))  # zero variance -> std floored at eps
    torch.testing.assert_close(n.std, torch.full((2, 1), 0.5))
    out = n(torch.tensor([[100.0]]))
    torch.testing.assert_close(out, torch.ones(2, 1, 1))


def test_targets_are_separate_copies_with_polyak_update() -> None:
    e = make_ensemble()
    updater = target_updater(e, 0.95)
    torch.testing.assert_close(e.target_params.data, e.params.data)
    names = sorted(e.params.keys(True, True))
    assert names and sorted(e.target_params.keys(True, True)) == names  # one target per parameter
    for name in names:
        t, p = e.target_params.get(name), e.params.get(name)
        assert t.data_ptr() != p.data_ptr() and not t.requires_grad, name
    old_target = e.target_params.data.clone()
    with torch.no_grad():
        for p in e.params.values(True, True):
            p.add_(1.0)
    obs, goal, act = torch.randn(4, OBS), torch.randn(4, GOAL), torch.randn(4, ACT)
    # the target net still computes the old function
    torch.testing.assert_close(e(obs, goal, act, target=True), loop_reference(e, obs, goal, act, False, target=True))
    assert not torch.allclose(e(obs, goal, act, target=True), e(obs, goal, act))
    updater.step()
    torch.testing.assert_close(e.target_params.data, old_target * 0.95 + e.params.data * 0.05)


def test_gradients_stay_within_each_member() -> None:
    e = make_ensemble()
    q = e(torch.randn(K, 8, OBS), torch.randn(K, 8, GOAL), torch.randn(K, 8, ACT), per_member=True)
    q[1].sum().backward()  # only member 1's output
    for p in e.params.values(True, True):
        grad = p.grad.reshape(K, -1).abs().sum(1)
        assert grad[1] > 0 and torch.all(grad[[0, 2, 3]] == 0)


def test_state_dict_round_trip() -> None:
    e = make_ensemble()
    updater = target_updater(e, 0.5)
    fit_normalizer(e)
    with torch.no_grad():
        for p in e.params.values(True, True):
            p.add_(0.1)
    updater.step()  # targets now differ from the online nets
    torch.manual_seed(123)
    f = EnsembleQFunction(OBS, GOAL, ACT, max_action=2.0, num_members=K, hidden=16, layers=2)
    f.load_state_dict(e.state_dict())
    x = (torch.randn(6, OBS), torch.randn(6, GOAL), torch.randn(6, ACT))
    torch.testing.assert_close(f(*x), e(*x))
    torch.testing.assert_close(f(*x, target=True), e(*x, target=True))


def test_single_member_is_rejected() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        EnsembleQFunction(OBS, GOAL, ACT, 1.0, num_members=1)

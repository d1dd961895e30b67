"""The gymnasium-robotics envs, in-process and in worker processes: specs, truncation, the
goal-override contract, seeding."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from vds_torchrl.envs.factory import make_env


@pytest.fixture(scope="module", params=[False, True], ids=["in_process", "workers"])
def push_env(request):
    env = make_env("FetchPush-v4", num_envs=2, seed=0, workers=request.param)
    yield env
    env.close()


def test_specs_and_dtypes(push_env):
    check_env_specs(push_env)
    td = push_env.reset()
    for key in ("observation", "achieved_goal", "desired_goal"):
        assert td[key].dtype == torch.float32
    assert td["observation"].shape == (2, 25) and td["desired_goal"].shape == (2, 3)
    assert td["is_success"].dtype == torch.bool


def test_truncation_not_termination(push_env):
    rollout = push_env.rollout(50, break_when_any_done=False)
    assert rollout.batch_size == (2, 50)
    truncated = rollout["next", "truncated"].squeeze(-1)
    assert not truncated[:, :-1].any() and truncated[:, -1].all()
    assert not rollout["next", "terminated"].any()


def test_env_reward_equals_family_reward(push_env):
    rollout = push_env.rollout(50, break_when_any_done=False)
    fam = push_env.family
    expected = fam.reward(rollout["next", "achieved_goal"], rollout["next", "desired_goal"])
    torch.testing.assert_close(rollout["next", "reward"].squeeze(-1), expected)
    success = fam.success(rollout["next", "achieved_goal"], rollout["next", "desired_goal"])
    assert torch.equal(rollout["next", "is_success"].squeeze(-1), success)


def test_goal_override_reaches_simulator(push_env):
    td = push_env.reset()
    # put the goal of env 0 on the object (achieved goal): the simulator must now report success
    new_goal = td["desired_goal"].clone()
    new_goal[0] = td["achieved_goal"][0]
    td["desired_goal"] = new_goal
    td["action"] = torch.zeros(2, 4)
    out = push_env.step(td)["next"]
    torch.testing.assert_close(push_env.simulator_goals(), new_goal, rtol=0, atol=1e-6)
    assert torch.equal(out["desired_goal"][0], new_goal[0])
    fam = push_env.family
    torch.testing.assert_close(out["reward"].squeeze(-1), fam.reward(out["achieved_goal"], new_goal))
    assert out["reward"][0].item() == 0.0 and out["is_success"][0].item()


@pytest.mark.parametrize(("env_id", "kwargs"), [("FetchReach-v4", {}), ("AntMaze_Open-v5", {"max_episode_steps": 20})])
def test_same_seed_same_episode(env_id, kwargs):
    a, b = (make_env(env_id, num_envs=2, seed=5, **kwargs) for _ in range(2))
    torch.manual_seed(0)
    ra = a.rollout(5, break_when_any_done=False)
    torch.manual_seed(0)
    rb = b.rollout(5, break_when_any_done=False)
    assert torch.equal(ra["next", "observation"], rb["next", "observation"])
    assert not torch.equal(ra["desired_goal"][0, 0], ra["desired_goal"][1, 0])  # copies differ
    a.close()
    b.close()


def test_rng_state_round_trip_replays_goals_and_candidates(push_env):
    state = push_env.rng_state()
    first = push_env.reset()["desired_goal"], push_env.sample_goal_candidates(16)
    push_env.set_rng_state(state)
    again = push_env.reset()["desired_goal"], push_env.sample_goal_candidates(16)
    for a, b in zip(first, again):
        assert torch.equal(a, b)


def test_reseeding_replays_the_episode(push_env):
    goals = []
    for _ in range(2):
        push_env.set_seed(5)
        goals.append(push_env.reset()["desired_goal"])
    assert torch.equal(goals[0], goals[1]) and not torch.equal(goals[0][0], goals[0][1])  # copies differ


def test_mazes_refuse_worker_processes():
    with pytest.raises(ValueError, match="env.workers=false"):
        make_env("vds_torchrl/MazeA-v0", workers=True)


def test_unknown_env_id_lists_choices():
    with pytest.raises(ValueError, match="env.id=FetchFoo-v4: unknown env id.*FetchReach-v4"):
        make_env("FetchFoo-v4")


def test_run_seeds_never_share_an_env_stream():
    """Copy i of run seed s must not replay copy j of run seed s' (seed + i chaining would: (0, 1) == (1, 0))."""
    goals = {}
    for seed in (0, 1, 2):
        env = make_env("FetchReach-v4", num_envs=2, seed=seed)
        td = env.reset()
        for i in range(2):
            goals[(seed, i)] = tuple(td["desired_goal"][i].tolist())
        env.close()
    assert len(set(goals.values())) == len(goals)


def test_in_process_copies_and_workers_share_the_seed_chain():
    """torchrl's ParallelEnv seeds worker i with the i-th link of its seed chain; the in-process env does too."""
    a = make_env("FetchReach-v4", num_envs=2, seed=3)
    b = make_env("FetchReach-v4", num_envs=2, seed=3, workers=True)
    assert torch.equal(a.reset()["desired_goal"], b.reset()["desired_goal"])
    a.close()
    b.close()


@pytest.mark.parametrize("env_id", ["FetchPush-v4", "AntMaze_UMaze-v5"])
def test_a_goal_injected_again_after_a_reset_reaches_the_simulator(env_id):
    """The env sets only goals that differ from the ones it last gave the simulators: a reset draws new
    ones, so injecting the previous episode's goal again must still reach the simulator."""
    env = make_env(env_id, num_envs=2, seed=0)
    td = env.reset()
    injected = td["achieved_goal"].clone()  # the goal under the gripper / the Ant: success if it arrives
    for _ in range(2):
        td["desired_goal"] = injected.clone()
        td["action"] = torch.zeros_like(env.action_spec.rand())
        out = env.step(td)["next"]
        torch.testing.assert_close(env.simulator_goals(), injected, rtol=0, atol=1e-6)
        assert torch.equal(out["is_success"].squeeze(-1), env.family.success(out["achieved_goal"], injected))
        td = env.reset()
        assert not torch.allclose(env.simulator_goals(), injected)  # the reset moved them
    env.close()


@pytest.mark.parametrize("env_id", ["FetchPush-v4", "AntMaze_UMaze-v5"])
def test_step_output_needs_none_of_torchrl_generic_completion(env_id):
    """The env skips torchrl's ``_step_proc_data`` (reward reshape, missing done keys) for speed: that
    is only sound if the generic completion would leave ``_step``'s output exactly as it is."""
    from torchrl.envs import EnvBase

    env = make_env(env_id, num_envs=2, seed=0)
    td = env.reset().set("action", env.action_spec.rand())
    out = env._step(td)
    completed = EnvBase._step_proc_data(env, out.clone())
    assert set(completed.keys(True, True)) == set(out.keys(True, True))
    for key in out.keys(True, True):
        assert completed[key].shape == out[key].shape and torch.equal(completed[key], out[key]), key
    env.close()

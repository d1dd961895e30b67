"""gymnasium-robotics goal envs (Fetch, Hand) as one batched TorchRL env.

Why not ``GymEnv`` + ``SerialEnv``: their per-step tensordict plumbing costs about as
much as the MuJoCo step itself, and they cannot hand a curriculum goal to the
simulator. This env steps ``num_envs`` unwrapped simulators in-process (the training
loop is update-bound on 2 cores, so worker processes would only compete for them),
casts float64 -> float32 once, and honours the goal-override contract: the
``desired_goal`` of the incoming step tensordict becomes the simulator's goal, so the
env's own reward, ``is_success`` and rendering use the curriculum's goal.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from vds_torchrl.envs.families import GoalFamily
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

_registered = False


def _register_robotics() -> None:
    global _registered
    if not _registered:
        try:  # its import-time notice concerns only the Adroit envs, which this project does not use
            from farama_notifications import notifications

            notifications.pop("gymnasium_robotics", None)
        except ImportError:
            pass
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        _registered = True


def _fetch_goals(sim, n: int, rng: np.random.Generator) -> np.ndarray:
    """Vectorised copy of gymnasium-robotics ``BaseFetchEnv._sample_goal`` (same distribution)."""
    goals = sim.initial_gripper_xpos[:3] + rng.uniform(-sim.target_range, sim.target_range, size=(n, 3))
    if sim.has_object:
        goals += sim.target_offset
        goals[:, 2] = sim.height_offset
        if sim.target_in_the_air:
            in_air = rng.uniform(size=n) < 0.5
            goals[:, 2] += np.where(in_air, rng.uniform(0, 0.45, size=n), 0.0)
    return goals


class RoboticsGoalEnv(EnvBase):
    """``num_envs`` copies of a gymnasium-robotics goal env, batched along dim 0.

    Episodes last exactly ``max_episode_steps`` steps and end by truncation only
    (``terminated`` is always False), so bootstrapping continues through the time limit.
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int = 2,
        max_episode_steps: int | None = None,
        device: str | torch.device = "cpu",
        keys: GoalKeys = DEFAULT_KEYS,
        batched: bool = True,
    ) -> None:
        if not batched and num_envs != 1:
            raise ValueError("an unbatched RoboticsGoalEnv holds exactly one simulator (num_envs=1)")

        _register_robotics()
        made = [self._make_simulator(env_id) for _ in range(num_envs)]
        self._sims = [m.unwrapped for m in made]
        self.env_id = env_id
        self.max_episode_steps = int(max_episode_steps or made[0].spec.max_episode_steps)
        self.family: GoalFamily = self._make_family(self._sims[0])
        self.keys = keys
        # unbatched (batch_size []) is the worker-process form: ParallelEnv stacks workers to [num_envs]
        super().__init__(device=device, batch_size=torch.Size([num_envs] if batched else []))
        space = made[0].observation_space
        goal_dim = space["desired_goal"].shape[0]
        obs_dim = space["observation"].shape[0] + (goal_dim if self.observe_achieved_goal else 0)
        act_space = made[0].action_space
        self.max_action = float(act_space.high[0])
        self.observation_dim, self.goal_dim, self.action_dim = obs_dim, goal_dim, act_space.shape[0]
        b = tuple(self.batch_size)
        self.observation_spec = Composite(
            {
                keys.observation: Unbounded((*b, obs_dim), dtype=torch.float32, device=device),
                keys.achieved_goal: Unbounded((*b, goal_dim), dtype=torch.float32, device=device),
                keys.desired_goal: Unbounded((*b, goal_dim), dtype=torch.float32, device=device),
                keys.is_success: Unbounded((*b, 1), dtype=torch.bool, device=device),
            },
            shape=b,
            device=device,
        )
        self.action_spec = Bounded(
            low=float(act_space.low[0]), high=self.max_action, shape=(*b, self.action_dim), device=device
        )
        self.reward_spec = Unbounded((*b, 1), dtype=torch.float32, device=device)
        self.full_done_spec = Composite(
            {
                key: Unbounded((*b, 1), dtype=torch.bool, device=device)
                for key in (keys.done, keys.terminated, keys.truncated)
            },
            shape=b,
            device=device,
        )
        # the goal is also an input: ParallelEnv forwards state entries of the step tensordict to its
        # workers, so this is what carries a curriculum's goal into a worker-process simulator
        self.state_spec = Composite(
            {keys.desired_goal: Unbounded((*b, goal_dim), dtype=torch.float32, device=device)},
            shape=b,
            device=device,
        )
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._flat_keys = all(isinstance(key, str) for key in dataclasses.astuple(keys))
        # the goal each simulator holds (NaN: not known), so that a step sets only the goals that changed
        self._sim_goals = np.full((num_envs, goal_dim), np.nan)
        # curricula draw candidate goals from their own stream (set_seed reseeds it); a per-instance
        # generator, so two unseeded envs never share one
        self._candidate_rng = np.random.default_rng()

    #: prepend ``achieved_goal`` to the policy's observation (envs whose ``observation`` lacks it, e.g. the Ant mazes)
    observe_achieved_goal = False

    # ---- simulator hooks: what differs between families of gymnasium-robotics envs (the Ant mazes override them)
    def _make_simulator(self, env_id: str) -> gym.Env:
        return gym.make(env_id)

    def _make_family(self, sim) -> GoalFamily:
        from vds_torchrl.envs.families import family_from_gym_env

        return family_from_gym_env(sim)

    def _set_simulator_goal(self, sim, goal: np.ndarray) -> None:
        sim.goal = goal.copy()

    def _reset_simulator(self, sim) -> dict:
        return sim.reset()[0]

    def _current_obs(self, sim) -> dict:
        return sim._get_obs()

    def _step_simulator(self, sim, action: np.ndarray) -> tuple[dict, float, bool]:
        """One step of ``sim``: its observation dict, the project's reward (-1 unless success, 0 at success), success."""
        obs, reward, _, _, info = sim.step(action)
        return obs, reward, bool(info["is_success"])

    def _is_success(self, sim, obs: dict) -> bool:
        return bool(sim._is_success(obs["achieved_goal"], obs["desired_goal"]))

    def _sample_simulator_goals(self, sim, n: int, rng: np.random.Generator) -> np.ndarray:
        """``[n, goal_dim]`` goals of ``sim``'s own distribution, drawn from ``rng`` (never the sim's stream)."""
        if hasattr(sim, "initial_gripper_xpos") and hasattr(sim, "target_range"):
            return _fetch_goals(sim, n, rng)
        saved = sim._np_random
        sim._np_random = rng
        try:
            return np.stack([sim._sample_goal() for _ in range(n)])
        finally:
            sim._np_random = saved

    @property
    def num_envs(self) -> int:
        return len(self._sims)

    @property
    def simulators(self) -> list:
        """The unwrapped gymnasium-robotics envs (for goal samplers and rendering)."""
        return self._sims

    def _obs_td(self, obs: list[dict], success: np.ndarray) -> dict:
        # numpy arrays in the entries' final shapes, filled row by row, then one from_numpy each: torch ops
        # cost microseconds each through the dispatcher (this function: 21 -> 11 us a batched Ant step, measured).
        # Fresh arrays every call: rollouts keep every step's tensors.
        k, n, shape = self.keys, self.num_envs, tuple(self.batch_size)
        observation = np.empty((n, self.observation_dim), np.float32)
        achieved = np.empty((n, self.goal_dim), np.float32)
        desired = np.empty((n, self.goal_dim), np.float32)
        lead = self.goal_dim if self.observe_achieved_goal else 0
        for i, o in enumerate(obs):
            achieved[i] = o["achieved_goal"]
            desired[i] = o["desired_goal"]
            observation[i, lead:] = o["observation"]
        if lead:
            observation[:, :lead] = achieved
        return {
            k.observation: torch.from_numpy(observation.reshape(*shape, -1)),
            k.achieved_goal: torch.from_numpy(achieved.reshape(*shape, -1)),
            k.desired_goal: torch.from_numpy(desired.reshape(*shape, -1)),
            k.is_success: torch.from_numpy(success.reshape(*shape, 1)),
        }

    def _make_td(self, out: dict) -> TensorDictBase:
        """The step/reset output. On CPU without TensorDict's per-entry checks: every entry is built here in
        its spec's shape and dtype, and the checks cost ~5 us of a ~40 us step (no-op simulators)."""
        if self._flat_keys and self.device.type == "cpu":
            return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=self.device, nested=False)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        k, n, column = self.keys, self.num_envs, (*self.batch_size, 1)
        # numpy(force=True) is detach + cpu in one call
        actions = tensordict.get(k.action).numpy(force=True).reshape(n, -1).astype(np.float64)
        goals = tensordict.get(k.desired_goal).numpy(force=True).reshape(n, -1).astype(np.float64)
        # goal-override contract (see module docstring), against a cache of the sims' goals: most steps carry
        # the goals of the step before, and comparing bytes is ~10x cheaper than an elementwise comparison
        if goals.tobytes() != self._sim_goals.tobytes():
            for i in np.flatnonzero((goals != self._sim_goals).any(axis=1)):
                self._set_simulator_goal(self._sims[i], goals[i])
                self._sim_goals[i] = goals[i]
        obs, rewards, success = [], np.empty(n, np.float32), np.empty(n, bool)
        for i, sim in enumerate(self._sims):
            o, rewards[i], success[i] = self._step_simulator(sim, actions[i])
            obs.append(o)
        np.add(self._elapsed, 1, out=self._elapsed)  # in place: `+=` would go through nn.Module.__setattr__
        truncated = (self._elapsed >= self.max_episode_steps).reshape(column)
        out = self._obs_td(obs, success)
        out[k.reward] = torch.from_numpy(rewards.reshape(column))
        # three arrays, not views of one: a consumer writing one flag in place must not change the others
        out[k.truncated] = torch.from_numpy(truncated)
        out[k.terminated] = torch.from_numpy(np.zeros(column, bool))
        out[k.done] = torch.from_numpy(truncated.copy())
        return self._make_td(out)

    def _step_proc_data(self, next_tensordict_out: TensorDictBase) -> TensorDictBase:
        # torchrl's version reshapes the reward and fills missing done keys; _step already writes every
        # done key and the reward in their specs' shapes (tested), and skipping it is ~6% of an Ant step
        if self.run_type_checks:
            return super()._step_proc_data(next_tensordict_out)
        return next_tensordict_out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        k = self.keys
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").view(-1).cpu().numpy()
        obs = []
        for i, sim in enumerate(self._sims):
            if mask is None or mask[i]:
                o = self._reset_simulator(sim)
                self._elapsed[i] = 0
                self._sim_goals[i] = sim.goal
            else:  # partial reset: the others report where they are
                o = self._current_obs(sim)
            obs.append(o)
        success = np.array([self._is_success(sim, o) for sim, o in zip(self._sims, obs)])
        out = self._obs_td(obs, success)
        for key in (k.done, k.terminated, k.truncated):
            out[key] = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return self._make_td(out)

    def _set_seed(self, seed: int | None) -> None:
        # copy i is seeded with the i-th link of torchrl's seed chain (seed, g(seed), g(g(seed)), ...), as
        # ParallelEnv seeds its workers: seed + i would give run seed 1's first copy the stream of run
        # seed 0's second one. gymnasium seeds np_random through reset.
        from torchrl._utils import seed_generator

        copy_seed = None if seed is None else int(seed)
        for sim in self._sims:
            sim.reset(seed=copy_seed)
            copy_seed = None if copy_seed is None else seed_generator(copy_seed)
        self._candidate_rng = np.random.default_rng(None if seed is None else int(seed) + 7_919)
        self._sim_goals[:] = np.nan  # the seeding resets drew new goals

    def sample_goal_candidates(self, n: int) -> torch.Tensor:
        """``[*batch_size, n, goal_dim]`` goals from each env's own goal distribution at its current state.

        Fetch: the env's ``_sample_goal`` vectorised (it depends on the episode's initial
        gripper position). Hand: the env's own ``_sample_goal`` called ``n`` times, with a
        separate random stream swapped in so proposing never shifts the env's goal sequence.
        """
        out = np.empty((self.num_envs, n, self.goal_dim), dtype=np.float64)
        for i, sim in enumerate(self._sims):
            out[i] = self._sample_simulator_goals(sim, n, self._candidate_rng)
        return torch.from_numpy(out.astype(np.float32)).reshape(*self.batch_size, n, -1).to(self.device)

    def goal_space(self):
        """The box of this env's goals for the box curricula (:mod:`vds_torchrl.envs.goal_space`).

        Fetch: the env's target box (fixed dims such as the table height drop out; PickAndPlace
        spans heights up to 0.45 above the table). Hand: the per-dim range of 2000 of the env's
        own goals (drawn from a fixed stream, so the same box every run) plus a 5% margin;
        quaternions renormalised.
        """
        from vds_torchrl.envs.goal_space import BoxGoalSpace

        sim = self._sims[0]
        if hasattr(sim, "initial_gripper_xpos") and hasattr(sim, "target_range"):
            centre = np.asarray(sim.initial_gripper_xpos[:3], dtype=np.float64).copy()
            low, high = centre - sim.target_range, centre + sim.target_range
            if sim.has_object:
                low, high = low + sim.target_offset, high + sim.target_offset
                low[2] = high[2] = sim.height_offset
                if sim.target_in_the_air:
                    high[2] = sim.height_offset + 0.45
            return BoxGoalSpace(torch.as_tensor(low), torch.as_tensor(high))
        saved = sim._np_random
        sim._np_random = np.random.default_rng(0)
        try:
            goals = np.stack([sim._sample_goal() for _ in range(2000)])
        finally:
            sim._np_random = saved
        quaternion = slice(3, 7) if self.goal_dim == 7 else None
        low, high = goals.min(0), goals.max(0)
        # 5% margin: HandReach's goals have Gaussian tails that 2000 draws do not reach
        margin = 0.05 * (high - low)
        return BoxGoalSpace(torch.as_tensor(low - margin), torch.as_tensor(high + margin), quaternion)

    def simulator_goals(self) -> torch.Tensor:
        """``[*batch_size, goal_dim]``: the goal each simulator holds now (what its reward uses)."""
        goals = np.stack([sim.goal for sim in self._sims]).astype(np.float32)
        return torch.from_numpy(goals).reshape(*self.batch_size, -1).to(self.device)

    def rng_state(self) -> dict:
        """Random streams of every copy (for exact resume at an episode boundary)."""
        return {
            "sims": [sim.np_random.bit_generator.state for sim in self._sims],
            "candidates": self._candidate_rng.bit_generator.state,
        }

    def set_rng_state(self, state: dict) -> None:
        for sim, sim_state in zip(self._sims, state["sims"], strict=True):
            sim.np_random.bit_generator.state = sim_state
        self._candidate_rng.bit_generator.state = state["candidates"]

    def close(self, *, raise_if_closed: bool = True) -> None:
        for sim in self._sims:
            sim.close()
        super().close(raise_if_closed=raise_if_closed)

"""gymnasium-robotics goal envs stepped in worker processes (torchrl ``ParallelEnv``).

Each worker holds one unbatched :class:`RoboticsGoalEnv`. Its ``desired_goal`` is a state
entry, so ``ParallelEnv`` copies the goal of the main process's step tensordict into the
worker before the step, and the worker's simulator takes it (the goal-override contract):
a curriculum transform stacked on this env in the main process reaches every simulator.
Use it when simulation, not the update, is the bottleneck (Hand envs, many cores).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import signal

import torch
from torchrl.envs import ParallelEnv

from vds_torchrl.envs.robotics import RoboticsGoalEnv
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys


def _start_method() -> str:
    """The process start method for the env workers: the interpreter's own, unless a launcher replaced it.

    Inside a joblib (loky) sweep job the default context is loky's: its pickler cannot carry
    ParallelEnv's shared-memory buffers, and a "spawn" child would try to restore that context
    and fail, so such jobs fork their env workers (spawn where fork does not exist).
    """
    current = multiprocessing.get_start_method(allow_none=True)
    if current in multiprocessing.get_all_start_methods():
        return current
    if current is None:
        return multiprocessing.get_context().get_start_method()
    return "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"


def _worker_env(env_id: str, *, parent_pid: int, **kwargs) -> RoboticsGoalEnv:
    """Build one worker's env; in a worker process, leave SIGINT/SIGTERM to the training process.

    A Ctrl-C or a scheduler's SIGTERM reaches the whole process group; the trainer answers it by
    finishing the cycle and writing a checkpoint, which needs its workers alive until it closes them.
    """
    if os.getpid() != parent_pid:  # torchrl also builds one env in the parent, for the specs
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from vds_torchrl.envs.factory import simulator_env_class

    return simulator_env_class(env_id)(env_id, **kwargs)


class WorkerGoalEnv(ParallelEnv):
    """``num_envs`` goal envs, one per worker process, with :class:`RoboticsGoalEnv`'s interface.

    Exposes ``family``, ``max_episode_steps``, ``max_action``, the dims,
    ``sample_goal_candidates`` (each worker samples from its own simulator, at its own
    current state), ``simulator_goals`` and per-worker ``rng_state``/``set_rng_state``.
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int = 2,
        max_episode_steps: int | None = None,
        device: str | torch.device = "cpu",
        keys: GoalKeys = DEFAULT_KEYS,
        mp_start_method: str | None = None,
    ) -> None:
        make_worker_env = functools.partial(
            _worker_env,
            env_id,
            parent_pid=os.getpid(),
            num_envs=1,
            max_episode_steps=max_episode_steps,
            keys=keys,
            batched=False,
        )
        # one probe simulator in this process for the metadata the trainer and curricula read
        probe = make_worker_env()
        meta = {
            "family": probe.family,
            "env_id": env_id,
            "max_episode_steps": probe.max_episode_steps,
            "max_action": probe.max_action,
            "observation_dim": probe.observation_dim,
            "goal_dim": probe.goal_dim,
            "action_dim": probe.action_dim,
            "keys": keys,
        }
        probe.close()
        super().__init__(num_envs, make_worker_env, device=device, mp_start_method=mp_start_method or _start_method())
        self.__dict__.update(meta)  # plain attributes: ParallelEnv.__getattr__ would dispatch them

    @property
    def num_envs(self) -> int:
        return self.num_workers

    def sample_goal_candidates(self, n: int) -> torch.Tensor:
        """``[num_envs, n, goal_dim]``: each worker's own goal distribution at its current state."""
        return torch.stack(self._call("sample_goal_candidates", [((n,), {})] * self.num_workers)).to(self.device)

    def goal_space(self):
        """The workers' common goal box (asked of the first worker; every copy has the same)."""
        return self._call("goal_space", [((), {})] * self.num_workers)[0]

    def simulator_goals(self) -> torch.Tensor:
        """``[num_envs, goal_dim]``: the goal each worker's simulator holds now."""
        return torch.stack(self._call("simulator_goals", [((), {})] * self.num_workers)).to(self.device)

    def rng_state(self) -> dict:
        """Every worker's random streams (exact resume at an episode boundary)."""
        return {"workers": self._call("rng_state", [((), {})] * self.num_workers)}

    def set_rng_state(self, state: dict) -> None:
        if len(state["workers"]) != self.num_workers:
            raise ValueError(
                f"the checkpoint holds {len(state['workers'])} env workers, this run has {self.num_workers}: "
                "resume with the same env.num_envs"
            )
        self._call("set_rng_state", [((s,), {}) for s in state["workers"]])

    def _call(self, method: str, per_worker: list[tuple[tuple, dict]]) -> list:
        """Call ``method`` in every worker with its own arguments; results in worker order."""
        if self.is_closed:
            self.start()
        for channel, call in zip(self.parent_channels, per_worker, strict=True):
            channel.send((method, call))
        return [channel.recv()[1] for channel in self.parent_channels]

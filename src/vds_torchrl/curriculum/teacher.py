"""The curriculum interface shared by the goal teachers: choose goals at reset, learn from episodes.

* :class:`GoalResetTransform` is the env transform every non-uniform curriculum uses: at each
  reset it asks the curriculum for goals (given each env's initial observation and the goal
  the env drew) and writes them into ``desired_goal``; the envs' goal-override contract makes
  them the simulator's goals, so reward and ``is_success`` follow.
* :class:`BoxTeacher` is a teacher in the unit box ``[0, 1]^d`` of the env's goal space
  (:mod:`vds_torchrl.envs.goal_space`): ``sample(n)`` proposes, ``update(points, returns,
  success)`` learns from finished episodes. ALP-GMM, Covar-GMM, RIAC and GoalGAN are ones.
* :class:`BoxTeacherCurriculum` connects a box teacher to the loop: its goals go through the
  goal space to the env, and :meth:`~BoxTeacherCurriculum.observe` hands every finished
  training episode (its goal in box coordinates, return scaled to [0, 1], last-step success)
  to the teacher.

Teachers draw every random number from the ``numpy.random.Generator`` they are given, and
their state holds tensors and plain values only, so checkpoints resume them exactly.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.transforms import Transform

from vds_torchrl.curriculum.base import Curriculum
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

RESET_KEY = "_reset"  # torchrl's partial-reset mask

#: ``propose(observation [n, obs_dim], env_goal [n, goal_dim]) -> goals [n, goal_dim]``
ProposeFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class GoalResetTransform(Transform):
    """Replace the goals of the envs being reset by ``propose(observation, env_goal)``.

    Args:
        propose: the curriculum's goal choice for ``n`` resetting envs.
        family: goal family used to recompute the reset's ``is_success`` for the new goals
            (default: the base env's ``family``).
        keys: tensordict key names.
        history: how many chosen goals :attr:`recent_goals` keeps (figures).
    """

    def __init__(self, propose: ProposeFn, family=None, keys: GoalKeys = DEFAULT_KEYS, history: int = 50) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.__dict__["propose"] = propose  # a bound method of the curriculum, not a submodule
        self._family, self.keys, self.history = family, keys, int(history)
        self.recent_goals: torch.Tensor | None = None  # [<= history, goal_dim], oldest first

    def goal_family(self):
        if self._family is None:
            try:
                self._family = getattr(self.parent.base_env, "family", None)
            except AttributeError:  # not attached to an env
                return None
        return self._family

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        k = self.keys
        num_envs = tensordict_reset.batch_size[0]
        mask = tensordict.get(RESET_KEY, None) if tensordict is not None else None
        mask = torch.ones(num_envs, dtype=torch.bool) if mask is None else mask.reshape(num_envs).to(torch.bool)
        if not bool(mask.any()):
            return tensordict_reset
        observation, goal = tensordict_reset.get(k.observation), tensordict_reset.get(k.desired_goal)
        chosen = self.propose(observation[mask], goal[mask]).to(goal.device, goal.dtype)
        new_goal = goal.clone()
        new_goal[mask] = chosen
        tensordict_reset.set(k.desired_goal, new_goal)
        achieved, success, family = (
            tensordict_reset.get(k.achieved_goal, None),
            tensordict_reset.get(k.is_success, None),
            self.goal_family(),
        )
        if achieved is not None and success is not None and family is not None:
            tensordict_reset.set(
                k.is_success, family.success(achieved, new_goal).reshape(success.shape).to(success.dtype)
            )
        recent = chosen if self.recent_goals is None else torch.cat([self.recent_goals, chosen])
        self.recent_goals = recent[-self.history :]
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict  # goals only change at reset


class BoxTeacher:
    """A teacher in ``[0, 1]^dim``: proposes goal points and learns from how episodes went.

    Subclasses implement :meth:`sample` and :meth:`update`; :meth:`density` (the teacher's
    sampling density on given points, for figures), :meth:`metrics` and the state methods
    have defaults. ``rng`` is the only source of randomness.
    """

    def __init__(self, dim: int, rng: np.random.Generator) -> None:
        self.dim, self.rng = int(dim), rng

    def sample(self, n: int) -> np.ndarray:
        """``[n, dim]`` points in the unit box."""
        raise NotImplementedError

    def update(self, points: np.ndarray, returns: np.ndarray, success: np.ndarray) -> None:
        """Learn from finished episodes: goal points ``[n, dim]``, returns in [0, 1] ``[n]``, success 0/1 ``[n]``."""
        raise NotImplementedError

    def density(self, points: np.ndarray) -> np.ndarray:
        """The teacher's sampling density at ``points [m, dim]`` (unnormalised; uniform by default)."""
        return np.ones(len(points))

    def metrics(self) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict:
        """Tensors and plain values only (checkpoints load with ``weights_only=True``)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


def rng_state(rng: np.random.Generator) -> dict:
    return rng.bit_generator.state  # nested dict of str and int: checkpoint-safe


class BoxTeacherCurriculum(Curriculum):
    """A :class:`BoxTeacher` in the env's goal space (:mod:`vds_torchrl.envs.goal_space`).

    Args:
        teacher: the teacher (built with ``rng``).
        goal_space: the env's ``goal_space()``.
        rng: the teacher's random stream (checkpointed here).
        episode_length: T, to scale returns ``sum r`` in ``[-T, 0]`` to ``[0, 1]``.
    """

    def __init__(
        self,
        teacher: BoxTeacher,
        goal_space,
        rng: np.random.Generator,
        episode_length: int,
        *,
        keys: GoalKeys = DEFAULT_KEYS,
        device: str | torch.device = "cpu",
    ) -> None:
        self.teacher, self.goal_space, self.rng = teacher, goal_space, rng
        self.episode_length, self.keys, self.device = int(episode_length), keys, torch.device(device)
        self.transform = GoalResetTransform(self.propose, keys=keys)
        self._episodes = 0

    @classmethod
    def in_goal_box(
        cls, cfg, env: EnvBase, salt: int, make_teacher: Callable[[int, np.random.Generator], BoxTeacher], **kwargs
    ) -> BoxTeacherCurriculum:
        """The builders' common part: ``make_teacher(dim, rng)`` in ``env``'s goal box, with the run-seeded
        stream ``teacher_rng(cfg.seed, salt)``; ``kwargs`` (``keys``, ``device``) go to the curriculum."""
        space, rng = env.goal_space(), teacher_rng(cfg.seed, salt)
        return cls(make_teacher(space.dim, rng), space, rng, env.max_episode_steps, **kwargs)

    def wrap_env(self, env: EnvBase) -> EnvBase:
        return TransformedEnv(env, self.transform)

    def propose(self, observation: torch.Tensor, env_goal: torch.Tensor) -> torch.Tensor:
        points = torch.as_tensor(self.teacher.sample(observation.shape[0]), dtype=torch.float32)
        return self.goal_space.to_goals(points).to(self.device)

    def observe(self, rollout: TensorDictBase) -> None:
        k = self.keys
        points = self.goal_space.from_goals(rollout.get(k.desired_goal)[:, 0]).cpu().numpy()
        rewards = rollout.get(("next", k.reward)).reshape(rollout.shape[0], -1)
        returns = ((rewards.sum(-1) + self.episode_length) / self.episode_length).clamp(0, 1).cpu().numpy()
        success = rollout.get(("next", k.is_success))[:, -1].reshape(-1).float().cpu().numpy()
        self.teacher.update(points.astype(np.float64), returns.astype(np.float64), success.astype(np.float64))
        self._episodes += len(points)

    def epoch_metrics(self) -> dict[str, float]:
        return {"episodes": float(self._episodes), **self.teacher.metrics()}

    def goal_density(self, goals: torch.Tensor) -> torch.Tensor:
        """The teacher's sampling density at env goals ``[m, goal_dim]`` (figures)."""
        points = self.goal_space.from_goals(goals).cpu().numpy().astype(np.float64)
        return torch.as_tensor(self.teacher.density(points), dtype=torch.float32)

    @property
    def recent_goals(self) -> torch.Tensor | None:
        return self.transform.recent_goals

    def state_dict(self) -> dict:
        return {
            "teacher": self.teacher.state_dict(),
            "rng": rng_state(self.rng),
            "episodes": self._episodes,
            "recent_goals": self.transform.recent_goals,
        }

    def load_state_dict(self, state: dict) -> None:
        self.teacher.load_state_dict(state["teacher"])
        self.rng.bit_generator.state = state["rng"]
        self._episodes = int(state.get("episodes", 0))
        self.transform.recent_goals = state.get("recent_goals")


def teacher_rng(seed: int, salt: int) -> np.random.Generator:
    """The teacher's own stream: seeded from the run's seed, apart from every other stream."""
    return np.random.default_rng([int(seed), int(salt)])

"""MEGA and OMEGA (Pitis et al. 2020, "Maximum Entropy Gain Exploration"; mrl ``curiosity.py``).

MEGA (:class:`MEGACurriculum`): at every reset, ``n_candidates`` achieved goals drawn from the
replay buffer are scored by a Gaussian KDE of the buffer's achieved goals; among those the agent
values at least ``cutoff`` (``Q(s0, pi(s0, g), g)`` at the episode's initial state), the least
dense one becomes the training goal: the agent is sent to the frontier of what it has reached,
but only where it believes it can get. The cutoff follows the recent success on those goals.
Deviation from mrl: that success is this project's (and the paper's) last-step success; mrl counts
a goal reached at any step. Where an agent can pass through a goal and leave it (Fetch pushing,
the Ant) ours is lower, so the cutoff rises more often and the chosen goals are a little easier.

OMEGA (:class:`OMEGACurriculum`): MEGA, but with probability ``alpha = 1 / max(b + KL(p_dg ||
p_ag), 1)`` the env's own goal is kept, so training moves to the desired goals once the achieved
goals cover them.

Everything random comes from the curriculum's numpy Generator, and the state holds tensors and
plain values only, so runs resume exactly from ``weights_only`` checkpoints.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, TransformedEnv

from vds_torchrl.curriculum.base import Curriculum
from vds_torchrl.curriculum.density import GaussianKDE
from vds_torchrl.curriculum.teacher import GoalResetTransform, rng_state, teacher_rng
from vds_torchrl.errors import ConfigError
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

__all__ = ["MEGACurriculum", "OMEGACurriculum", "cutoff_floor", "make_mega_curriculum", "make_omega_curriculum"]

SUCCESS_WINDOW = 10  # mrl: chosen-goal episodes per cutoff decision (the window is emptied after a change)


def cutoff_floor(gamma: float, episode_length: int) -> float:
    """The lowest cutoff: the discounted return of failing for 80% of an episode (mrl, gamma capped at 0.99)."""
    if gamma >= 1.0:
        return -0.8 * episode_length
    r = min(gamma, 0.99)
    return -(1 - r ** (0.8 * episode_length)) / (1 - r)


class MEGACurriculum(Curriculum):
    """Least-density achieved goals above a Q cutoff (MEGA).

    Args:
        agent: provides ``value(observation, goal)``, the only part of the agent used.
        replay: the agent's :class:`~vds_torchrl.replay.her.EpisodeReplayBuffer` (candidates and KDE data).
        gamma: discount, for the cutoff's floor.
        episode_length: T, for the cutoff's floor.
        rng: the curriculum's random stream (:func:`~vds_torchrl.curriculum.teacher.teacher_rng`).
        n_candidates: achieved goals scored per reset.
        kde_bandwidth: KDE bandwidth on standardised achieved goals.
        kde_refit_every: cycles between KDE fits (the first fit is at the first cycle with episodes).
        kde_samples: achieved goals per fit.
        cutoff_init: the initial cutoff, also its cap (mrl).
        cutoff_step: the cutoff change per decision.
        cutoff_success_low, cutoff_success_high: the success band of the chosen goals.
    """

    name = "mega"

    def __init__(
        self,
        agent,
        replay,
        *,
        gamma: float,
        episode_length: int,
        rng: np.random.Generator,
        n_candidates: int = 500,
        kde_bandwidth: float = 0.1,
        kde_refit_every: int = 10,
        kde_samples: int = 10000,
        cutoff_init: float = -3.0,
        cutoff_step: float = 1.0,
        cutoff_success_low: float = 0.3,
        cutoff_success_high: float = 0.7,
        keys: GoalKeys = DEFAULT_KEYS,
        device: str | torch.device = "cpu",
        history: int = 50,
    ) -> None:
        if replay is None or agent is None:  # built outside vds-train without the run's parts
            raise ConfigError(
                f"curriculum={self.name} draws its goals from the run's episode replay buffer and scores them with "
                "the agent's critic: pass agent= and replay= (the run's EpisodeReplayBuffer) to its builder"
            )
        self.agent, self.replay, self.rng, self.keys, self.device = agent, replay, rng, keys, torch.device(device)
        self.episode_length, self.n_candidates = int(episode_length), int(n_candidates)
        self.refit_every, self.kde_samples = int(kde_refit_every), int(kde_samples)
        self.kde = GaussianKDE(kde_bandwidth)
        self.floor = cutoff_floor(gamma, self.episode_length)
        self.cutoff_init, self.cutoff_step = float(cutoff_init), float(cutoff_step)
        self.success_low, self.success_high = float(cutoff_success_low), float(cutoff_success_high)
        self.cutoff = self.min_cutoff = max(self.cutoff_init, self.floor)
        self.transform = GoalResetTransform(self.propose, keys=keys, history=history)
        self._window: deque[float] = deque(maxlen=SUCCESS_WINDOW)
        self._min_q = math.inf  # lowest candidate Q since the last cutoff decision (mrl's min_cutoff)
        self._cycles = 0
        self._pending = torch.zeros(0)  # goals chosen since the last observe, to recognise their episodes
        self._reset_stats()

    def wrap_env(self, env: EnvBase) -> EnvBase:
        return TransformedEnv(env, self.transform)

    def _reset_stats(self) -> None:
        self._stats = {"resets": 0, "kept": 0, "density_sum": 0.0, "chosen": 0, "success_sum": 0.0, "episodes": 0}

    # ------------------------------------------------------------------ the replay's achieved goals
    def _achieved(self, shape: tuple[int, ...]) -> torch.Tensor:
        """Achieved goals of uniform (stored episode, frame) pairs, ``[*shape, goal_dim]``, on the device."""
        ag = self.replay.storage._storage.get(self.keys.achieved_goal)  # [capacity, T + 1, goal_dim]
        n = int(np.prod(shape))
        rows = torch.as_tensor(self.rng.integers(len(self.replay), size=n), device=ag.device)
        frames = torch.as_tensor(self.rng.integers(ag.shape[1], size=n), device=ag.device)
        goals = ag[rows, frames].as_subclass(torch.Tensor)  # the ring writer fills rows 0..len-1 first
        return goals.to(self.device, torch.float32).reshape(*shape, ag.shape[-1])

    def refit(self) -> None:
        """Fit the achieved-goal KDE on ``kde_samples`` stored achieved goals."""
        n = min(self.kde_samples, len(self.replay) * (self.episode_length + 1))
        self.kde.fit(self._achieved((n,)))

    # ------------------------------------------------------------------ the goal choice
    def propose(self, observation: torch.Tensor, env_goal: torch.Tensor) -> torch.Tensor:
        """Goals for ``n`` resetting envs from their initial observations ``[n, obs]`` and own goals ``[n, goal]``."""
        n = observation.shape[0]
        obs, env_goal = observation.to(self.device, torch.float32), env_goal.to(self.device, torch.float32)
        self._stats["resets"] += n
        if len(self.replay) == 0:  # nothing achieved yet: the env's own goals
            self._stats["kept"] += n
            return env_goal
        if not self.kde.ready:  # mrl fits on demand too
            self.refit()
        candidates = self._achieved((n, self.n_candidates))
        q = self.agent.value(obs.unsqueeze(1).expand(-1, self.n_candidates, -1), candidates).float()  # [n, N]
        log_p = self.kde.log_density(candidates)  # [n, N]
        self._min_q = min(self._min_q, float(q.min()))
        viable = q >= self.cutoff
        least_dense = torch.where(viable, log_p, torch.inf).argmin(1)
        # none viable: the highest-Q candidate (mrl scores those -1e-8 * Q, above every viable score)
        idx = torch.where(viable.any(1), least_dense, q.argmax(1))
        rows = torch.arange(n, device=self.device)
        chosen = candidates[rows, idx]
        keep = self._keep_env_goal(obs, env_goal)
        goals = torch.where(keep.unsqueeze(-1), env_goal, chosen)
        mine = ~keep
        self._stats["kept"] += int(keep.sum())
        self._stats["chosen"] += int(mine.sum())
        self._stats["density_sum"] += float(log_p[rows, idx][mine].exp().sum())
        self._pending = torch.cat([self._pending.reshape(-1, goals.shape[-1]), goals[mine].cpu()])
        return goals

    def _keep_env_goal(self, observation: torch.Tensor, env_goal: torch.Tensor) -> torch.Tensor:
        """Which envs keep their own goal (``[n]`` bool): none in MEGA."""
        return torch.zeros(observation.shape[0], dtype=torch.bool, device=self.device)

    # ------------------------------------------------------------------ learning
    def observe(self, rollout: TensorDictBase) -> None:
        """Record the last-step success of the finished episodes whose goals were chosen here."""
        k = self.keys
        goals = rollout.get(k.desired_goal)[:, 0].cpu()
        success = rollout.get(("next", k.is_success))[:, -1].reshape(-1).float().cpu()
        if self._pending.numel():  # an episode is ours when its goal is one this curriculum chose
            mine = (goals.unsqueeze(1) == self._pending.unsqueeze(0)).all(-1).any(-1)
            for s in success[mine].tolist():
                self._window.append(s)
            self._stats["success_sum"] += float(success[mine].sum())
            self._stats["episodes"] += int(mine.sum())
        self._pending = torch.zeros(0)

    def update_cutoff(self) -> None:
        """mrl's rule, once the window is full: high success lowers the cutoff (harder goals), low raises it."""
        if len(self._window) < SUCCESS_WINDOW:
            return
        # lowering the cutoff below every Q seen would change nothing but the time to come back
        self.min_cutoff = max(self.floor, min(self._min_q, self.min_cutoff))
        self._min_q = math.inf
        success = float(np.mean(self._window))
        if success >= self.success_high:
            self.cutoff = max(self.min_cutoff, self.cutoff - self.cutoff_step)
            self._window.clear()
        elif success <= self.success_low:
            self.cutoff = max(min(self.cutoff_init, self.cutoff + self.cutoff_step), self.floor)
            self._window.clear()

    def train_cycle(self, replay) -> dict[str, float]:
        self.update_cutoff()
        if len(self.replay) and (not self.kde.ready or self._cycles % self.refit_every == 0):
            self.refit()
        self._cycles += 1
        return {}

    # ------------------------------------------------------------------ metrics and figures
    def epoch_metrics(self) -> dict[str, float]:
        s = self._stats
        metrics = {"cutoff": self.cutoff}
        if s["resets"]:
            metrics["kept_env_goal"] = s["kept"] / s["resets"]
        if s["chosen"]:
            metrics["chosen_density"] = s["density_sum"] / s["chosen"]
        if s["episodes"]:
            metrics["chosen_success"] = s["success_sum"] / s["episodes"]
        self._reset_stats()
        return metrics

    @property
    def recent_goals(self) -> torch.Tensor | None:
        """The last (up to 50) training goals, oldest first."""
        return self.transform.recent_goals

    def goal_density(self, goals: torch.Tensor) -> torch.Tensor:
        """The achieved-goal KDE's density at ``goals [m, goal_dim]`` (zeros before the first fit)."""
        if not self.kde.ready:
            return torch.zeros(goals.shape[0])
        return self.kde.log_density(goals.to(self.device)).exp().cpu()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
            "rng": rng_state(self.rng),
            "kde": self.kde.state_dict(),
            "cutoff": self.cutoff,
            "min_cutoff": self.min_cutoff,
            "min_q": self._min_q,
            "window": list(self._window),
            "cycles": self._cycles,
            "pending": self._pending,
            "stats": dict(self._stats),
            "recent_goals": self.transform.recent_goals,
        }

    def load_state_dict(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.kde.load_state_dict(state["kde"], self.device)
        self.cutoff, self.min_cutoff, self._min_q = state["cutoff"], state["min_cutoff"], state["min_q"]
        self._window = deque(state["window"], maxlen=SUCCESS_WINDOW)
        self._cycles, self._pending = int(state["cycles"]), state["pending"]
        self._stats = dict(state["stats"])
        self.transform.recent_goals = state["recent_goals"]


class OMEGACurriculum(MEGACurriculum):
    """MEGA that keeps the env's own goal with probability ``alpha`` (OMEGA).

    ``alpha = 1 / max(omega_bias + KL(p_dg || p_ag), 1)``, the KL estimated on the last
    ``omega_dg_samples`` env goals (the ones handed to :meth:`propose`) as the mean of
    ``log p_dg - log p_ag``, ``p_dg`` a KDE of those goals (same bandwidth and standardisation
    as ``p_ag``), refitted with ``p_ag``. As mrl, an env goal below the Q cutoff is replaced anyway.
    """

    name = "omega"

    def __init__(self, agent, replay, *, omega_bias: float = -3.0, omega_dg_samples: int = 1000, **kwargs) -> None:
        super().__init__(agent, replay, **kwargs)
        self.bias, self.dg_samples = float(omega_bias), int(omega_dg_samples)
        self.dg_kde = GaussianKDE(self.kde.bandwidth)
        self.alpha = 0.0  # mrl: pure MEGA until the first fit
        self._desired = torch.zeros(0)  # [<= omega_dg_samples, goal_dim] the env's goals, oldest first

    def propose(self, observation: torch.Tensor, env_goal: torch.Tensor) -> torch.Tensor:
        goal = env_goal.to(self.device, torch.float32)
        self._desired = torch.cat([self._desired.to(goal).reshape(-1, goal.shape[-1]), goal])[-self.dg_samples :]
        return super().propose(observation, env_goal)

    def _keep_env_goal(self, observation: torch.Tensor, env_goal: torch.Tensor) -> torch.Tensor:
        coin = torch.as_tensor(self.rng.random(observation.shape[0]), device=self.device) < self.alpha
        return coin & (self.agent.value(observation, env_goal).float() >= self.cutoff)

    def refit(self) -> None:
        super().refit()
        if self._desired.numel():
            self.dg_kde.fit(self._desired, self.kde.mean, self.kde.std)  # ag's standardisation (mrl)
            kl = float((self.dg_kde.log_density(self._desired) - self.kde.log_density(self._desired)).mean())
            self.alpha = 1.0 / max(self.bias + kl, 1.0)

    def epoch_metrics(self) -> dict[str, float]:
        return {**super().epoch_metrics(), "alpha": self.alpha}

    def state_dict(self) -> dict:
        return {
            **super().state_dict(),
            "alpha": self.alpha,
            "desired": self._desired,
            "dg_kde": self.dg_kde.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.alpha, self._desired = float(state["alpha"]), state["desired"].to(self.device)
        self.dg_kde.load_state_dict(state["dg_kde"], self.device)


def _settings(cfg, env: EnvBase, gamma: float, salt: int) -> dict:
    c = cfg.curriculum
    return {
        "gamma": float(gamma),
        "episode_length": int(env.max_episode_steps),
        "rng": teacher_rng(cfg.seed, salt),
        "n_candidates": c.n_candidates,
        "kde_bandwidth": c.kde_bandwidth,
        "kde_refit_every": c.kde_refit_every,
        "kde_samples": c.kde_samples,
        "cutoff_init": c.cutoff_init,
        "cutoff_step": c.cutoff_step,
        "cutoff_success_low": c.cutoff_success_low,
        "cutoff_success_high": c.cutoff_success_high,
    }


def make_mega_curriculum(
    cfg, env, agent, replay, gamma, device, keys: GoalKeys = DEFAULT_KEYS, autocast=None, **_
) -> MEGACurriculum:
    """Build :class:`MEGACurriculum` from ``cfg.curriculum`` (``agent.value`` carries its own autocast)."""
    return MEGACurriculum(agent, replay, **_settings(cfg, env, gamma, 1_005), keys=keys, device=device)


def make_omega_curriculum(
    cfg, env, agent, replay, gamma, device, keys: GoalKeys = DEFAULT_KEYS, autocast=None, **_
) -> OMEGACurriculum:
    """Build :class:`OMEGACurriculum` from ``cfg.curriculum``."""
    c = cfg.curriculum
    return OMEGACurriculum(
        agent,
        replay,
        omega_bias=c.omega_bias,
        omega_dg_samples=c.omega_dg_samples,
        **_settings(cfg, env, gamma, 1_006),
        keys=keys,
        device=device,
    )

"""The proposal half of VDS: score candidate goals by ensemble disagreement, sample one per reset.

At every reset of a training env, :class:`VDSGoalTransform` draws ``N`` candidate goals
from the env's own goal distribution (``sample_goal_candidates``), scores each with the
population std (ddof 0) of ``Q_e(s0, pi(s0, g), g)`` over the K ensemble members at the
episode's actual initial state ``s0``, and samples the training goal with probability
``f(std) / sum f(std)`` (paper Section 3, Algorithm 1). The goal is written into the reset
tensordict's ``desired_goal``; the goal-override contract of the envs then makes it the
simulator's goal from the first step on, so the env's own reward and ``is_success`` follow it.

The curriculum that trains the ensemble is :mod:`vds_torchrl.curriculum.vds`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.transforms import Transform

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys
from vds_torchrl.modules.ensemble import EnsembleQFunction
from vds_torchrl.modules.precision import FP32, Autocast

__all__ = ["DISAGREEMENT_FUNCTIONS", "VDSGoalTransform", "goal_probabilities", "member_std_mean", "value_disagreement"]

RESET_KEY = "_reset"  # torchrl's partial-reset mask
UNIFORM_FALLBACK_BELOW = 1e-12

# f: ensemble std -> unnormalised sampling weight (paper Appendix D). "var" and "square" are
# the same number (the population variance is the square of the population std); both
# names exist because the config and the paper use them. "tanh" is tanh(std) as in the paper's
# Appendix E (the authors' released code applies tanh to the variance instead).
DISAGREEMENT_FUNCTIONS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "identity": lambda std: std,
    "var": torch.square,
    "square": torch.square,
    "exp": torch.exp,
    "tanh": torch.tanh,
    "uniform": torch.ones_like,
}


def goal_probabilities(std: torch.Tensor, f: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """``p = f(std) / sum f(std)`` along the last dim; uniform rows where the sum is ~0 or not finite."""
    weight = f(std)
    total = weight.sum(-1, keepdim=True)
    ok = torch.isfinite(total) & (total > UNIFORM_FALLBACK_BELOW)
    uniform = torch.full_like(weight, 1.0 / weight.shape[-1])
    return torch.where(ok, weight / torch.where(ok, total, torch.ones_like(total)), uniform)


@torch.no_grad()
def value_disagreement(
    ensemble: EnsembleQFunction,
    policy: TensorDictModuleBase,
    observation: torch.Tensor,
    goals: torch.Tensor,
    keys: GoalKeys = DEFAULT_KEYS,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Std (ddof 0) and mean over members of ``Q_e(s0, pi(s0, g), g)``; both ``[B, N]``.

    ``observation [B, obs_dim]`` is each env's initial state, ``goals [B, N, goal_dim]`` its
    candidates. One policy call and one ensemble call cover all ``B * N`` pairs.
    """
    b, n = goals.shape[:2]
    obs = observation.unsqueeze(1).expand(b, n, observation.shape[-1])
    td = TensorDict({keys.observation: obs, keys.desired_goal: goals}, batch_size=[b, n], device=goals.device)
    action = policy(td).get(keys.action)
    return member_std_mean(ensemble(obs, goals, action).squeeze(-1))  # [K, B, N] -> 2 x [B, N]


def member_std_mean(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Population std (ddof 0) and mean over the member dim 0, in two passes.

    Written out because ``torch.std_mean`` over a short leading dim takes a slow per-output path on CPU:
    0.3-0.6 ms for ``[3, 2, 1000]`` against 0.02-0.04 ms this way (``benchmarks/vds_overhead.py``, ``member_std_mean_us``).
    """
    mean = q.mean(0)
    return (q - mean).square_().mean(0).sqrt_(), mean


class VDSGoalTransform(Transform):
    """Env transform that replaces each reset env's goal by a VDS sample.

    Args:
        ensemble: the value ensemble (not registered here: the curriculum owns it).
        policy: the agent's deterministic policy, ``a = pi(s0, g)`` (not registered either).
        n_candidates: N candidates per env per reset.
        disagreement: name of ``f`` in :data:`DISAGREEMENT_FUNCTIONS`.
        candidate_sampler: ``n -> [num_envs, n, goal_dim]``; default: the base env's
            ``sample_goal_candidates``.
        family: goal family used to recompute the reset's ``is_success`` for the new goal;
            default: the base env's ``family``.
        keys: tensordict key names.
        history: how many chosen goals to keep in :attr:`recent_goals` (for heat maps).
        generator: RNG of the goal draw (default: torch's global RNG).

    Partial resets (a ``_reset`` mask) only change the goals of the envs being reset.
    The env batch must be one-dimensional ``[num_envs]``.
    """

    def __init__(
        self,
        ensemble: EnsembleQFunction,
        policy: TensorDictModuleBase,
        n_candidates: int = 1000,
        disagreement: str = "identity",
        *,
        candidate_sampler: Callable[[int], torch.Tensor] | None = None,
        family=None,
        keys: GoalKeys = DEFAULT_KEYS,
        history: int = 50,
        generator: torch.Generator | None = None,
        autocast: Autocast = FP32,
    ) -> None:
        if disagreement not in DISAGREEMENT_FUNCTIONS:
            raise ValueError(
                f"unknown disagreement {disagreement!r}; choose one of {', '.join(DISAGREEMENT_FUNCTIONS)}"
            )
        if n_candidates < 1:
            raise ValueError(f"n_candidates must be >= 1, got {n_candidates}")
        super().__init__(in_keys=[], out_keys=[])
        # plain attributes, not submodules: the ensemble belongs to the curriculum, the policy to the agent
        self.__dict__["ensemble"] = ensemble
        self.__dict__["policy"] = policy
        self.n_candidates, self.disagreement, self.keys = int(n_candidates), disagreement, keys
        self.f = DISAGREEMENT_FUNCTIONS[disagreement]
        self._candidate_sampler, self._family = candidate_sampler, family
        self.history, self.generator, self.autocast = int(history), generator, autocast
        self.recent_goals: torch.Tensor | None = None  # [<= history, goal_dim], oldest first
        self.last_proposal: dict[str, torch.Tensor] = {}
        self._stats: list[torch.Tensor] = []  # per proposal: disagreement mean, std, goal entropy
        self._proposal_ms: list[float] = []

    # ------------------------------------------------------------------ wiring
    def _base_env(self) -> EnvBase | None:
        """The innermost env, or None when the transform is not attached to one."""
        try:
            parent = self.parent
        except AttributeError:  # "transform parent uninitialized"
            return None
        return None if parent is None else parent.base_env

    def sample_candidates(self, n: int) -> torch.Tensor:
        """``[num_envs, n, goal_dim]`` candidates from the env's own goal distribution at its current state."""
        if self._candidate_sampler is None:
            env = self._base_env()
            if env is None or not hasattr(env, "sample_goal_candidates"):
                raise RuntimeError(
                    "VDSGoalTransform needs candidate goals: attach it to a goal env with sample_goal_candidates "
                    "(TransformedEnv(env, transform)) or pass candidate_sampler="
                )
            self._candidate_sampler = env.sample_goal_candidates
        return self._candidate_sampler(n)

    def goal_family(self):
        """The goal family used to recompute ``is_success`` at reset (None: leave it as the env wrote it)."""
        if self._family is None:
            self._family = getattr(self._base_env(), "family", None)
        return self._family

    # ------------------------------------------------------------------ proposal
    @torch.no_grad()
    def propose(self, observation: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
        """One VDS goal per row: ``observation [B, obs_dim]``, ``candidates [B, N, goal_dim]`` -> ``[B, goal_dim]``."""
        with self.autocast():  # the networks' precision; their Q values come out fp32
            std, q_mean = value_disagreement(self.ensemble, self.policy, observation, candidates, self.keys)
        p = goal_probabilities(std, self.f)
        choice = torch.multinomial(p, 1, generator=self.generator).squeeze(-1)
        chosen = candidates[torch.arange(candidates.shape[0], device=candidates.device), choice]
        entropy = torch.special.entr(p).sum(-1).mean()
        self._stats.append(torch.stack([std.mean(), std.std(correction=0), entropy]))
        self.last_proposal = {
            "candidates": candidates,
            "std": std,
            "q_mean": q_mean,
            "probabilities": p,
            "chosen": chosen,
        }
        recent = chosen if self.recent_goals is None else torch.cat([self.recent_goals, chosen])
        self.recent_goals = recent[-self.history :]
        return chosen

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        t0 = time.perf_counter()
        k = self.keys
        num_envs = tensordict_reset.batch_size[0]
        mask = tensordict.get(RESET_KEY, None) if tensordict is not None else None
        if mask is not None:
            mask = mask.reshape(num_envs).to(torch.bool)
            if not bool(mask.any()):
                return tensordict_reset
        candidates = self.sample_candidates(self.n_candidates)  # [num_envs, N, goal_dim]
        observation = tensordict_reset.get(k.observation)
        goal = tensordict_reset.get(k.desired_goal)
        if mask is None or bool(mask.all()):
            new_goal = self.propose(observation, candidates).to(goal.dtype)
        else:
            new_goal = goal.clone()
            new_goal[mask] = self.propose(observation[mask], candidates[mask]).to(goal.dtype)
        tensordict_reset.set(k.desired_goal, new_goal)
        # the env computed the reset's is_success against its own goal; recompute it for ours
        achieved = tensordict_reset.get(k.achieved_goal, None)
        success = tensordict_reset.get(k.is_success, None)
        family = self.goal_family()
        if achieved is not None and success is not None and family is not None:
            tensordict_reset.set(
                k.is_success, family.success(achieved, new_goal).reshape(success.shape).to(success.dtype)
            )
        if new_goal.device.type == "cuda":
            torch.cuda.synchronize(new_goal.device)  # so the latency below is the real one
        self._proposal_ms.append((time.perf_counter() - t0) * 1e3)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        # goals only change at reset; steps pass through untouched
        return next_tensordict

    # ------------------------------------------------------------------ metrics
    def pop_metrics(self) -> dict[str, float]:
        """Means over the proposals since the last call (empty if there were none), then reset."""
        if not self._stats:
            return {}
        mean = torch.stack(self._stats).mean(0).tolist()
        ms = sum(self._proposal_ms) / max(1, len(self._proposal_ms))
        self._stats, self._proposal_ms = [], []
        return {"disagreement_mean": mean[0], "disagreement_std": mean[1], "goal_entropy": mean[2], "proposal_ms": ms}

    def pending_state(self) -> dict:
        """The not yet reported proposal statistics and the recent goals (for exact mid-epoch resume)."""
        return {
            "stats": torch.stack(self._stats) if self._stats else None,
            "proposal_ms": list(self._proposal_ms),
            "recent_goals": self.recent_goals,
        }

    def load_pending_state(self, state: dict) -> None:
        stats = state.get("stats")
        self._stats = [] if stats is None else list(stats.unbind(0))
        self._proposal_ms = [float(v) for v in state.get("proposal_ms", [])]
        self.recent_goals = state.get("recent_goals")

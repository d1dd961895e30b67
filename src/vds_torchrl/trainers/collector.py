"""Training episodes through a torchrl collector: one batch = one whole episode per env.

``EpisodeCollector`` is torchrl's ``Collector`` (formerly ``SyncDataCollector``) over the curriculum-wrapped env with
``frames_per_batch = num_envs * T``. Two details keep it equal to ``env.rollout(T)``, which
this project used before and whose semantics the paper's Algorithm 1 has:

* the next episode's goals are drawn when the next batch starts, after this cycle's updates
  (a VDS proposal must see the freshly trained ensemble and policy): :func:`defer_resets` hides
  the time-limit ``done`` from the collector's automatic reset, and the collector resets every
  env at the start of each batch instead;
* the collector is built at the first batch, so its initial reset is that episode's reset
  (also after a resume, when the env's RNG streams have been restored).
"""

from __future__ import annotations

import contextlib

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.batched_envs import BatchedEnvBase
from torchrl.envs.transforms import Transform


def defer_resets(done_keys):
    """A post-``step_mdp`` hook that keeps the collector from resetting a finished episode at once.

    The stored step keeps its ``("next", "done")``; only the carried state the policy would read
    next loses it, so ``step_and_maybe_reset`` does not reset mid-cycle (the next batch resets it).
    """

    def hook(tensordict: TensorDictBase, tensordict_: TensorDictBase):
        for key in done_keys:
            done = tensordict_.get(key, None)
            if done is not None:
                tensordict_.set(key, torch.zeros_like(done))
        return tensordict, tensordict_

    return hook


class DeferReset(Transform):
    """:func:`defer_resets` as a transform, for envs whose own ``step_and_maybe_reset`` runs no hook
    (torchrl's batched envs, e.g. ``env.workers=true`` without a curriculum transform)."""

    _defer = None  # the hook, built at the first step: the parent's done keys are known only by then

    def _post_step_mdp_hooks(self, tensordict: TensorDictBase, tensordict_: TensorDictBase):
        if self._defer is None:
            self._defer = defer_resets(self.parent.done_keys)
        return self._defer(tensordict, tensordict_)


class EpisodeCollector:
    """Collect one episode of ``episode_length`` steps per env per call, as ``[num_envs, T]``.

    The deferral hook sits on the innermost env while a batch is collected: torchrl's
    ``TransformedEnv`` runs its base env's hook after its transforms', and an extra
    ``TransformedEnv`` layer of its own cost ~8% of a FetchPush step (``benchmarks/env_step.py``).
    """

    def __init__(self, env: EnvBase, policy: TensorDictModuleBase, episode_length: int) -> None:
        inner = env
        while isinstance(inner, TransformedEnv):
            inner = inner.base_env
        if isinstance(env, BatchedEnvBase):  # its own step_and_maybe_reset skips hooks: wrap it
            self.env, self._hooked = TransformedEnv(env, DeferReset(), auto_unwrap=False), None
        else:  # leave the curriculum's env as it is
            self.env, self._hooked = env, inner
        self.policy, self.episode_length = policy, int(episode_length)
        self._collector: Collector | None = None

    @contextlib.contextmanager
    def _deferring(self):
        if self._hooked is None:
            yield
            return
        previous = self._hooked.__dict__.get("_post_step_mdp_hooks")
        defer = defer_resets(self.env.done_keys)

        def hook(tensordict, tensordict_):
            if previous is not None:
                tensordict, tensordict_ = previous(tensordict, tensordict_)
            return defer(tensordict, tensordict_)

        self._hooked._post_step_mdp_hooks = hook
        try:
            yield
        finally:
            if previous is None:
                del self._hooked._post_step_mdp_hooks
            else:
                self._hooked._post_step_mdp_hooks = previous

    def _build(self) -> Collector:
        return Collector(
            self.env,
            self.policy,
            frames_per_batch=self.env.batch_size.numel() * self.episode_length,
            total_frames=-1,  # endless: the trainer decides when to stop
            reset_at_each_iter=False,  # the first batch uses the construction-time reset
            track_traj_ids=False,
            trust_policy=True,
            # stack the steps as env.rollout does: with buffers the collector probes the policy once (an RNG draw)
            use_buffers=False,
            auto_register_policy_transforms=False,  # the policy is stateless: no InitTracker or recurrent state
        )

    def start_next(self, random_active: bool = False) -> None:
        """Nothing: the next episodes start when :meth:`collect` is called (no overlap)."""

    @torch.no_grad()
    def collect(self, random_active: bool = False) -> TensorDictBase:
        """The next batch of whole episodes, ``[num_envs, T]`` (``random_active``: set on the policy by the trainer)."""
        with self._deferring():
            if self._collector is None:
                self._collector = self._build()
                batch = self._collector.next()
                self._collector.reset_at_each_iter = True  # from now on, each batch starts with a reset
                return batch
            return self._collector.next()

    def state_dict(self) -> dict:
        return {}  # nothing in flight between cycles

    def load_state_dict(self, state: dict) -> None:
        pass

    def shutdown(self) -> None:
        if self._collector is not None:
            self._collector.shutdown(close_env=False)
            self._collector = None

"""Episode replay with HER "future" relabelling as a sampler + transform pair.

Storage: one row per episode with its ``T + 1`` frames (frame ``t`` holds ``o_t``,
``ag_t``, ``g``, ``u_t``; ``u_T`` is padding), in a torchrl ``LazyTensorStorage``. Every
step is stored once; the next observation of step ``t`` is frame ``t + 1`` of the same row.
Since a row is always a whole episode, the ring writer's wrap-around can never mix
episodes.

:class:`FutureGoalSampler` draws a uniform transition ``(episode, t)`` and a future
step ``t' ~ U{t+1, ..., T}`` and gathers the three frames ``t, t+1, t'`` in one indexing
call; :class:`HindsightRelabel` turns those ``[B, 3]`` frames into a ``[B]`` transition
tensordict, replacing the goal by ``ag_{t'}`` with probability ``relabel_probability``
and recomputing the reward with the env family's vectorised reward.
"""

from __future__ import annotations

import torch
from tensordict import MemoryMappedTensor, TensorDict, TensorDictBase, is_tensor_collection
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.envs.transforms import Transform

from vds_torchrl.envs.families import GoalFamily
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

CURRENT, NEXT, FUTURE = 0, 1, 2
RELABELLED_KEY = "her_relabelled"
# How many of the frames (t, t+1, t') HindsightRelabel reads, per key (see _frames_read)
_FRAMES_READ = {"observation": 2, "achieved_goal": 3, "desired_goal": 1, "action": 1}


class FutureGoalSampler(Sampler):
    """Uniform transitions over stored episodes plus one uniform later step each.

    Returns the index ``(episode[B, 3], frame[B, 3])`` with frames ``(t, t + 1, t')``,
    ``t ~ U{0..T-1}`` and ``t' ~ U{t+1..T}`` (Baselines' ``future_t``: strictly after t).
    """

    def __init__(self, episode_length: int, generator: torch.Generator | None = None) -> None:
        self.episode_length = episode_length
        self.generator = generator

    def draw(self, episode_ids: torch.Tensor, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Index of ``batch_size`` transitions drawn from the given episode rows."""
        T = self.episode_length
        pick = torch.randint(len(episode_ids), (batch_size,), generator=self.generator, device=episode_ids.device)
        episode = episode_ids[pick]
        t = torch.randint(T, (batch_size,), generator=self.generator, device=episode_ids.device)
        offset = (torch.rand(batch_size, generator=self.generator, device=episode_ids.device) * (T - t)).long()
        future = t + 1 + offset.clamp_max(T - t - 1)
        frames = torch.stack([t, t + 1, future], dim=-1)
        return episode.unsqueeze(-1).expand(-1, 3), frames

    def sample(self, storage, batch_size: int):
        n = len(storage)
        if n == 0:
            raise RuntimeError("cannot sample from an empty replay buffer: collect episodes first")
        return self.draw(torch.arange(n), batch_size), {}

    def _empty(self) -> None:
        pass

    def dumps(self, path) -> None:
        pass

    def loads(self, path) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        pass


class HindsightRelabel(Transform):
    """Replay transform: ``[B, 3]`` frames ``(t, t+1, t')`` -> ``[B]`` HER transitions.

    Output keys: observation, desired_goal (possibly relabelled), action at the root;
    ``next``: observation, desired_goal, achieved_goal, reward (recomputed), done and
    terminated (False: these tasks only truncate, so the target always bootstraps).
    ``relabel_probability = 1 - 1 / (1 + replay_k)`` (0.8 for replay_k = 4); 0 disables HER.
    """

    def __init__(
        self,
        family: GoalFamily,
        relabel_probability: float = 0.8,
        keys: GoalKeys = DEFAULT_KEYS,
        generator: torch.Generator | None = None,
    ) -> None:
        if not 0.0 <= relabel_probability <= 1.0:
            raise ValueError(f"relabel_probability must be in [0, 1], got {relabel_probability}")
        super().__init__()
        self.family, self.relabel_probability, self.keys, self.generator = family, relabel_probability, keys, generator

    def forward(self, frames: TensorDictBase) -> TensorDictBase:
        return self.relabel(frames, self.relabel_probability)

    def relabel(self, frames: TensorDictBase, relabel_probability: float) -> TensorDictBase:
        """The transitions of ``frames`` with a given relabel probability (``forward`` uses the configured one)."""
        k = self.keys
        obs = frames.get(k.observation)
        ag = frames.get(k.achieved_goal)
        goal = frames.get(k.desired_goal)[:, CURRENT]
        batch = obs.shape[0]
        relabel = torch.rand(batch, generator=self.generator, device=obs.device) < relabel_probability
        goal = torch.where(relabel.unsqueeze(-1), ag[:, FUTURE], goal)
        next_ag = ag[:, NEXT]
        reward = self.family.reward(next_ag, goal).unsqueeze(-1)
        not_done = torch.zeros(batch, 1, dtype=torch.bool, device=obs.device)
        return TensorDict(
            {
                k.observation: obs[:, CURRENT],
                k.achieved_goal: ag[:, CURRENT],
                k.desired_goal: goal,
                k.action: frames.get(k.action)[:, CURRENT],
                RELABELLED_KEY: relabel,
                "next": {
                    k.observation: obs[:, NEXT],
                    k.achieved_goal: next_ag,
                    k.desired_goal: goal,
                    k.reward: reward,
                    k.done: not_done,
                    k.terminated: not_done.clone(),
                },
            },
            batch_size=[batch],
            device=obs.device,
        )

    # Transform's env-side API is unused: this transform only lives in a replay buffer
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict


def rollout_to_episodes(rollout: TensorDictBase, keys: GoalKeys = DEFAULT_KEYS) -> TensorDict:
    """Turn an ``env.rollout`` result ``[B, T]`` into ``[B, T + 1]`` episode frames."""
    k = keys
    frames = {}
    for key in (k.observation, k.achieved_goal, k.desired_goal, k.is_success):
        root = rollout.get(key)
        last = rollout.get(("next", key))[:, -1:]
        frames[key] = torch.cat([root, last], dim=1)
    action = rollout.get(k.action)
    frames[k.action] = torch.cat([action, torch.zeros_like(action[:, :1])], dim=1)
    b, t = rollout.batch_size
    return TensorDict(frames, batch_size=[b, t + 1], device=rollout.device)


class EpisodeReplayBuffer(ReplayBuffer):
    """torchrl ``ReplayBuffer`` over whole episodes with HER relabelling at sample time.

    ``capacity`` counts transitions (as Baselines' ``buffer_size``); it holds
    ``capacity // episode_length`` episodes. ``extend`` takes ``[n_episodes, T + 1]``
    frames (see :func:`rollout_to_episodes`) and returns the rows written.
    """

    def __init__(
        self,
        capacity: int,
        episode_length: int,
        family: GoalFamily,
        relabel_probability: float = 0.8,
        batch_size: int | None = None,
        keys: GoalKeys = DEFAULT_KEYS,
        device: str | torch.device = "cpu",
        storage=None,
    ) -> None:
        n_episodes = max(1, capacity // episode_length)
        self.episode_length = episode_length
        self.keys = keys
        super().__init__(
            storage=storage if storage is not None else LazyTensorStorage(n_episodes, device=device),
            sampler=FutureGoalSampler(episode_length),
            transform=HindsightRelabel(family, relabel_probability, keys),
            batch_size=batch_size,
        )

    @property
    def relabel(self) -> HindsightRelabel:
        return self._transform[0]

    @property
    def n_transitions(self) -> int:
        return len(self) * self.episode_length

    def sample_from(
        self, episode_ids: torch.Tensor, batch_size: int, relabel_probability: float | None = None
    ) -> TensorDict:
        """HER transitions drawn from the given episode rows only (for normaliser updates)."""
        index = self._sampler.draw(episode_ids, batch_size)
        frames = self._gather(index)
        her = self.relabel
        return her.relabel(frames, her.relabel_probability if relabel_probability is None else relabel_probability)

    # ------------------------------------------------------------------ fast gather
    def _frames_read(self) -> tuple[tuple, ...]:
        """``(key, m)``: :class:`HindsightRelabel` reads frames ``(t, t+1, t')[:m]`` of ``key``, nothing else."""
        k = self.keys
        return tuple((getattr(k, name), m) for name, m in _FRAMES_READ.items())

    def _gather(self, index: tuple[torch.Tensor, torch.Tensor]) -> TensorDictBase:
        """The frames ``index = (episode[B, 3], frame[B, 3])`` of the storage, for the relabel transform.

        Same values as ``self._storage.get(index)`` for every key and frame the transform
        reads (so the same HER batch), but gathered straight from the storage's tensors:
        one flat row index and one ``index_select`` per key, only for the frames that
        key needs. Any storage other than contiguous plain or memory-mapped tensors
        (lists, other tensor types, not yet initialised) goes through ``storage.get``.
        """
        data = getattr(self._storage, "_storage", None)
        episode, frame = index
        if not is_tensor_collection(data) or data.batch_dims < 2:
            return self._storage.get(index)
        width = data.batch_size[1]
        tensors = []
        for key, m in self._frames_read():
            v = data.get(key, None)
            if not (type(v) is torch.Tensor or type(v) is MemoryMappedTensor) or not v.is_contiguous():
                return self._storage.get(index)
            tensors.append((key, m, v))
        device = tensors[0][2].device
        flat = episode.to(device) * width + frame.to(device)  # [B, 3] rows of the [n_episodes * (T + 1)] view
        batch = flat.shape[0]
        out = TensorDict({}, batch_size=[batch], device=device)
        for key, m, v in tensors:
            rows = v.view(-1, *v.shape[2:]).index_select(0, flat[:, :m].reshape(-1)).as_subclass(torch.Tensor)
            out.set(key, rows.view(batch, m, *v.shape[2:]))
        return out

    def _sample(self, batch_size: int):
        """torchrl's ``_sample`` with :meth:`_gather` in place of ``storage.get`` (same draws, same batch).

        Used only in the default set-up (this sampler, the relabel transform alone, no
        pinned memory, sample units or generation tracking); anything else runs torchrl's.
        """
        fast = (
            isinstance(self._sampler, FutureGoalSampler)
            and len(self._transform) == 1
            and getattr(self, "_sample_unit", None) is None
            and not getattr(self, "_pin_memory", False)
            and not getattr(self._writer, "tracks_generations", False)
            and getattr(self._collate_fn, "__name__", None) == "_collate_id"
        )
        if not fast:
            return super()._sample(batch_size)
        with self._replay_lock, self._write_lock:
            index, info = self._sampler.sample(self._storage, batch_size)
            info["index"] = index
            frames = self._gather(index)
        return self._transform(frames), info

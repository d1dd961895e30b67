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
and recomputing the reward with the env family's vectorised reward. With mrl's "actual"
relabelling on (``actual_probability > 0``), the sampler adds a fourth frame, frame 0 of a
uniformly drawn stored episode, whose desired goal replaces the goal of another share of
the transitions (mrl's ``futureactual``).
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from tensordict import MemoryMappedTensor, TensorDict, TensorDictBase, is_tensor_collection
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.envs.transforms import Transform

from vds_torchrl.envs.families import GoalFamily
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

CURRENT, NEXT, FUTURE, OTHER = 0, 1, 2, 3
RELABELLED_KEY = "her_relabelled"  # future or actual relabelled
ACTUAL_KEY = "her_actual"  # relabelled with another episode's desired goal (only with actual relabelling on)
# How many of the frames (t, t+1, t') HindsightRelabel reads, per key (see FrameGatherMixin)
_FRAMES_READ = {"observation": 2, "achieved_goal": 3, "desired_goal": 1, "action": 1}


class FutureGoalSampler(Sampler):
    """Uniform transitions over stored episodes plus one uniform later step each.

    Returns the index ``(episode[B, 3], frame[B, 3])`` with frames ``(t, t + 1, t')``,
    ``t ~ U{0..T-1}`` and ``t' ~ U{t+1..T}`` (Baselines' ``future_t``: strictly after t).
    ``other_goal``: a fourth column ``(e', 0)``, ``e'`` uniform over the same episode rows
    (mrl's "actual" goals; it may be the transition's own episode, as in mrl).
    """

    def __init__(self, episode_length: int, generator: torch.Generator | None = None, other_goal: bool = False) -> None:
        self.episode_length = episode_length
        self.generator = generator
        self.other_goal = other_goal

    def draw(self, episode_ids: torch.Tensor, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Index of ``batch_size`` transitions drawn from the given episode rows."""
        T = self.episode_length
        pick = torch.randint(len(episode_ids), (batch_size,), generator=self.generator, device=episode_ids.device)
        episode = episode_ids[pick]
        t = torch.randint(T, (batch_size,), generator=self.generator, device=episode_ids.device)
        offset = (torch.rand(batch_size, generator=self.generator, device=episode_ids.device) * (T - t)).long()
        future = t + 1 + offset.clamp_max(T - t - 1)
        frames = torch.stack([t, t + 1, future], dim=-1)
        if not self.other_goal:
            return episode.unsqueeze(-1).expand(-1, 3), frames
        pick = torch.randint(len(episode_ids), (batch_size,), generator=self.generator, device=episode_ids.device)
        episodes = torch.cat([episode.unsqueeze(-1).expand(-1, 3), episode_ids[pick].unsqueeze(-1)], dim=-1)
        return episodes, torch.cat([frames, torch.zeros_like(t).unsqueeze(-1)], dim=-1)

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
    ``actual_probability``: the share whose goal becomes the desired goal of frame ``OTHER``
    (another stored episode's); one uniform draw per transition splits the batch into
    future ``[0, p_f)``, actual ``[p_f, p_f + p_a)`` and original goals, as mrl's multinomial.
    """

    def __init__(
        self,
        family: GoalFamily,
        relabel_probability: float = 0.8,
        keys: GoalKeys = DEFAULT_KEYS,
        generator: torch.Generator | None = None,
        actual_probability: float = 0.0,
    ) -> None:
        if not 0.0 <= relabel_probability <= 1.0:
            raise ValueError(f"relabel_probability must be in [0, 1], got {relabel_probability}")
        if not 0.0 <= actual_probability <= 1.0 - relabel_probability + 1e-9:
            raise ValueError(f"actual_probability must be in [0, 1 - relabel_probability], got {actual_probability}")
        super().__init__()
        self.family, self.relabel_probability, self.keys, self.generator = family, relabel_probability, keys, generator
        self.actual_probability = actual_probability

    #: every transition gets a future goal (mrl's ``future_warm_up``; set by :class:`EpisodeReplayBuffer`)
    future_only = False

    def forward(self, frames: TensorDictBase) -> TensorDictBase:
        if self.future_only:
            out = self.relabel(frames, 1.0)
            if self.actual_probability > 0:  # the same keys as after the warm-up
                out.set(ACTUAL_KEY, torch.zeros_like(out.get(RELABELLED_KEY)))
            return out
        return self.relabel(frames, self.relabel_probability, self.actual_probability)

    def relabel(
        self, frames: TensorDictBase, relabel_probability: float, actual_probability: float = 0.0
    ) -> TensorDictBase:
        """The transitions of ``frames`` with given future and actual shares (``forward``: the configured ones)."""
        k = self.keys
        obs = frames.get(k.observation)
        ag = frames.get(k.achieved_goal)
        desired = frames.get(k.desired_goal)
        goal = desired[:, CURRENT]
        batch = obs.shape[0]
        u = torch.rand(batch, generator=self.generator, device=obs.device)
        future = u < relabel_probability
        goal = torch.where(future.unsqueeze(-1), ag[:, FUTURE], goal)
        relabel, extra = future, {}
        if actual_probability > 0:
            actual = ~future & (u < relabel_probability + actual_probability)
            goal = torch.where(actual.unsqueeze(-1), desired[:, OTHER], goal)
            relabel, extra = future | actual, {ACTUAL_KEY: actual}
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
                **extra,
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


class FrameGatherMixin:
    """Storage mixin: ``get((episode[B, 3], frame[B, 3]))`` reads only what HER relabelling needs.

    Why not the plain ``get``: indexing the whole ``[n_episodes, T + 1]`` tensordict with a
    ``[B, 3]`` index pair copies every key at all three frames through tensordict's generic
    indexing; one flat ``index_select`` per key, limited to ``frames_read[key]`` leading frames,
    gives the same values for what :class:`HindsightRelabel` reads at about 0.6x the cost
    (``benchmarks/her_sampling.py``). Any other index, or storage contents other than
    contiguous plain or memory-mapped tensors, go through the parent's ``get``.
    """

    frames_read: dict | None = None  # key -> number of leading frames of (t, t+1, t') to read

    def get(self, index):
        data = getattr(self, "_storage", None)
        fast = (
            self.frames_read
            and isinstance(index, tuple)
            and len(index) == 2
            and all(isinstance(i, torch.Tensor) and i.ndim == 2 for i in index)
            and is_tensor_collection(data)
            and data.batch_dims >= 2
        )
        if not fast:
            return super().get(index)
        tensors = []
        for key, m in self.frames_read.items():
            v = data.get(key, None)
            if not (type(v) is torch.Tensor or type(v) is MemoryMappedTensor) or not v.is_contiguous():
                return super().get(index)
            tensors.append((key, m, v))
        episode, frame = index
        device = tensors[0][2].device
        flat = episode.to(device) * data.batch_size[1] + frame.to(device)  # rows of the [n_episodes * (T + 1)] view
        batch = flat.shape[0]
        out = TensorDict({}, batch_size=[batch], device=device)
        for key, m, v in tensors:
            rows = v.view(-1, *v.shape[2:]).index_select(0, flat[:, :m].reshape(-1)).as_subclass(torch.Tensor)
            out.set(key, rows.view(batch, m, *v.shape[2:]))
        return out


class EpisodeStorage(FrameGatherMixin, LazyTensorStorage):
    """In-memory ``[n_episodes, T + 1]`` episode rows with the HER frame gather."""


class EpisodeMemmapStorage(FrameGatherMixin, LazyMemmapStorage):
    """Memory-mapped ``[n_episodes, T + 1]`` episode rows (replay above the memory budget)."""


class EpisodeReplayBuffer(ReplayBuffer):
    """torchrl ``ReplayBuffer`` over whole episodes with HER relabelling at sample time.

    ``capacity`` counts transitions (as Baselines' ``buffer_size``); it holds
    ``capacity // episode_length`` episodes. ``extend`` takes ``[n_episodes, T + 1]``
    frames (see :func:`rollout_to_episodes`) and returns the rows written. While it holds at
    most ``future_warm_up`` transitions, every sample is relabelled with a future goal (mrl).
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
        actual_probability: float = 0.0,
        future_warm_up: int = 0,
    ) -> None:
        n_episodes = max(1, capacity // episode_length)
        self.future_warm_up = int(future_warm_up)
        self.episode_length = episode_length
        self.keys = keys
        self._rows_device = device
        storage = storage if storage is not None else EpisodeStorage(n_episodes, device=device)
        if isinstance(storage, FrameGatherMixin):
            storage.frames_read = {getattr(keys, name): m for name, m in _FRAMES_READ.items()}
            if actual_probability > 0:  # the desired goal of frame OTHER too
                storage.frames_read[keys.desired_goal] = OTHER + 1
        super().__init__(
            storage=storage,
            sampler=FutureGoalSampler(episode_length, other_goal=actual_probability > 0),
            transform=HindsightRelabel(family, relabel_probability, keys, actual_probability=actual_probability),
            batch_size=batch_size,
        )

    @property
    def relabel(self) -> HindsightRelabel:
        return self._transform[0]

    def extend(self, data, *args, **kwargs):
        rows = super().extend(data, *args, **kwargs)
        # stored transitions = env steps collected (until the ring wraps, long after any warm-up)
        self.relabel.future_only = self.n_transitions <= self.future_warm_up
        return rows

    @property
    def n_transitions(self) -> int:
        return len(self) * self.episode_length

    #: most transitions :meth:`sample_batches` draws in one call (bounds its memory with mrl's 200 x 4000)
    max_draw = 1 << 16

    def sample_batches(self, n: int) -> Iterator[TensorDictBase]:
        """``n`` batches of ``batch_size``, drawn together: one index draw, gather and relabelling per
        :attr:`max_draw` transitions, each batch a view into them.

        The same distribution as ``n`` calls of :meth:`sample` with nothing stored in between (the
        loop's updates of a cycle), at a fraction of their cost (``benchmarks/her_sampling.py``). The
        random numbers are drawn in another order, so the batches differ from those ``n`` calls'.
        """
        size = self._batch_size
        per_draw = max(1, self.max_draw // size)
        for start in range(0, n, per_draw):
            # _sample: sample()'s draw, gather and transform without its warning that the size is not batch_size
            yield from self._sample(min(per_draw, n - start) * size)[0].split(size)

    def sample_from(
        self, episode_ids: torch.Tensor, batch_size: int, relabel_probability: float | None = None
    ) -> TensorDict:
        """HER transitions drawn from the given episode rows only (for normaliser updates).

        Actual goals come from those rows too; an explicit ``relabel_probability`` turns actual relabelling off.
        """
        frames = self._storage.get(self._sampler.draw(episode_ids, batch_size))
        her = self.relabel
        if relabel_probability is None:
            return her.relabel(frames, her.relabel_probability, her.actual_probability)
        return her.relabel(frames, relabel_probability)

    def episodes_state(self) -> dict:
        """The stored episodes and the ring writer's position, as tensors and ints (checkpoints)."""
        n = len(self)
        # plain tensors: a memory-mapped storage hands out MemoryMappedTensor, which weights_only loads refuse
        rows = self._storage._storage[:n].apply(lambda t: t.as_subclass(torch.Tensor)).to_dict() if n else {}
        return {"rows": rows, "n": n, "writer": self._writer.state_dict()}

    def load_episodes_state(self, state: dict) -> None:
        """Refill from :meth:`episodes_state` (replaces what is stored)."""
        self.empty()
        if state["n"]:
            rows = TensorDict(state["rows"], batch_size=[state["n"], self.episode_length + 1], device=self._rows_device)
            self.extend(rows)
        self._writer.load_state_dict(state["writer"])

"""Latency of one HER ``sample(256)`` with 1e6 stored transitions: ours vs torchrl's HERReplayBuffer.

Data: 20000 episodes of T = 50 random FetchPush-shaped transitions (observation 25,
goal 3, action 4), the same numbers in both buffers:

* ours: :class:`vds_torchrl.replay.her.EpisodeReplayBuffer` (one row per episode with
  its T + 1 frames, future goal drawn by index arithmetic, reward recomputed by the
  Fetch goal family), ``relabel_probability=0.8``.
* torchrl 0.15: ``torchrl.data.replay_buffers.HERReplayBuffer`` over a
  ``LazyTensorStorage(1e6)`` of flat transitions (root observation/achieved_goal/
  desired_goal/action, ``next`` observation/achieved_goal/desired_goal/reward/done/
  terminated, ``done`` at the last step of each episode), ``strategy="future"``,
  ``her_ratio=0.8``, ``achieved_goal_key=("next", "achieved_goal")`` (so its future goal
  is ``ag_{t'}`` with ``t'`` in ``(t, T]`` as in ours and Baselines) and the same
  vectorised reward.

Both are timed alternately in blocks after a warm-up; the figure is the median of the
per-call times (also reported for a batch of 3000, the VDS ensemble's). torchrl's episode-boundary cache is built on the first sample after a
write; its rebuild cost is reported apart (``torchrl_cache_rebuild_ms``: in training it
is paid once per cycle, i.e. once per 40 samples).

    python benchmarks/her_sampling.py [--quick] [--threads N] [--out PATH]

Writes ``benchmarks/results/her_sampling.json`` (``--quick``: ``her_sampling.quick.json``).
"""

from __future__ import annotations

import os
import statistics
import time
import warnings

import torch
from tensordict import TensorDict

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result

N_EPISODES, T = 20_000, 50
OBS, GOAL, ACT = 25, 3, 4
BATCH = 256
BIG_BATCH = 3000
HER_RATIO = 0.8
DISTANCE_THRESHOLD = 0.05  # Fetch


def make_episodes(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    e, f = N_EPISODES, T + 1
    return {
        "observation": torch.randn(e, f, OBS, generator=g),
        "achieved_goal": 1.3 + 0.1 * torch.randn(e, f, GOAL, generator=g),
        "desired_goal": (1.3 + 0.1 * torch.randn(e, 1, GOAL, generator=g)).expand(e, f, GOAL).contiguous(),
        "action": torch.rand(e, f, ACT, generator=g) * 2 - 1,
    }


def make_ours(ep: dict[str, torch.Tensor], family):
    from vds_torchrl.replay.her import EpisodeReplayBuffer

    frames = TensorDict(
        {**ep, "is_success": torch.zeros(N_EPISODES, T + 1, 1, dtype=torch.bool)}, batch_size=[N_EPISODES, T + 1]
    )
    frames.get("action")[:, -1] = 0.0  # u_T is padding
    rb = EpisodeReplayBuffer(N_EPISODES * T, T, family, HER_RATIO, batch_size=BATCH)
    rb.extend(frames)
    return rb


def make_torchrl(ep: dict[str, torch.Tensor], family):
    from torchrl.data import LazyTensorStorage
    from torchrl.data.replay_buffers import HERReplayBuffer

    obs, ag, dg, act = ep["observation"], ep["achieved_goal"], ep["desired_goal"][:, :T], ep["action"][:, :T]
    done = torch.zeros(N_EPISODES, T, 1, dtype=torch.bool)
    done[:, -1] = True
    td = TensorDict(
        {
            "observation": obs[:, :T],
            "achieved_goal": ag[:, :T],
            "desired_goal": dg,
            "action": act,
            "next": {
                "observation": obs[:, 1:],
                "achieved_goal": ag[:, 1:],
                "desired_goal": dg,
                "reward": family.reward(ag[:, 1:], dg).unsqueeze(-1),
                "done": done,
                "terminated": torch.zeros_like(done),
            },
        },
        batch_size=[N_EPISODES, T],
    ).reshape(-1)

    def reward_fn(batch):
        return family.reward(batch.get(("next", "achieved_goal")), batch.get("desired_goal")).unsqueeze(-1)

    rb = HERReplayBuffer(
        reward_fn,
        her_ratio=HER_RATIO,
        strategy="future",
        achieved_goal_key=("next", "achieved_goal"),
        storage=LazyTensorStorage(N_EPISODES * T),
        batch_size=BATCH,
    )
    rb.extend(td)
    return rb


def storage_mb(rb) -> float:
    td = rb._storage._storage
    return sum(v.numel() * v.element_size() for v in td.values(True, True)) / 2**20


def time_calls(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    parser = benchmark_parser("her_sampling", __doc__, "fewer calls (same 1e6 transitions)", threads=None)
    args = parser.parse_args()
    os.environ.setdefault("RL_WARNINGS", "0")
    warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")  # sample(3000) on a batch_size=256 buffer
    set_threads(args.threads)
    from vds_torchrl.envs.families import DistanceThresholdFamily

    t_start = time.perf_counter()
    load_start = os.getloadavg()[0]
    family = DistanceThresholdFamily(GOAL, DISTANCE_THRESHOLD)
    ep = make_episodes()
    ours, theirs = make_ours(ep, family), make_torchrl(ep, family)
    del ep
    assert ours.n_transitions == len(theirs) == N_EPISODES * T

    t0 = time.perf_counter()
    theirs.sample()  # builds the episode-boundary cache
    first_torchrl = time.perf_counter() - t0
    rebuild = []
    for _ in range(5):
        t0 = time.perf_counter()
        theirs._build_episode_cache(theirs._storage)
        rebuild.append(time.perf_counter() - t0)

    blocks, per_block, warmup = (6, 50, 20) if args.quick else (20, 100, 100)
    time_calls(ours.sample, warmup)
    time_calls(theirs.sample, warmup)
    t_ours: list[float] = []
    t_theirs: list[float] = []
    for b in range(blocks):  # alternate, swapping who goes first, so load changes hit both
        pair = [(ours.sample, t_ours), (theirs.sample, t_theirs)]
        for fn, acc in pair if b % 2 == 0 else pair[::-1]:
            acc += time_calls(fn, per_block)

    # the VDS ensemble's batch: 3 members x 1000 transitions per update
    n_big = 50 if args.quick else 200
    big_ours, big_theirs = [], []
    for fn, acc in ((lambda: ours.sample(BIG_BATCH), big_ours), (lambda: theirs.sample(BIG_BATCH), big_theirs)):
        time_calls(fn, 10)
        acc += time_calls(fn, n_big)

    a, b = ours.sample(), theirs.sample()
    assert a.batch_size == b.batch_size == torch.Size([BATCH])
    relabelled = torch.stack([ours.sample().get("her_relabelled").float().mean() for _ in range(50)]).mean().item()

    ours_ms, torchrl_ms = 1e3 * statistics.median(t_ours), 1e3 * statistics.median(t_theirs)
    result = {
        "ours_ms": ours_ms,
        "torchrl_ms": torchrl_ms,
        "ratio": ours_ms / torchrl_ms,
        "target_ratio": 1.0,
        "quick": args.quick,
        "n_transitions": N_EPISODES * T,
        "batch_size": BATCH,
        "calls_each": len(t_ours),
        "ours_p10_p90_ms": [1e3 * statistics.quantiles(t_ours, n=10)[i] for i in (0, 8)],
        "torchrl_p10_p90_ms": [1e3 * statistics.quantiles(t_theirs, n=10)[i] for i in (0, 8)],
        "ours_ms_batch3000": 1e3 * statistics.median(big_ours),
        "torchrl_ms_batch3000": 1e3 * statistics.median(big_theirs),
        "torchrl_first_sample_ms": 1e3 * first_torchrl,
        "torchrl_cache_rebuild_ms": 1e3 * statistics.median(rebuild),
        "ours_relabelled_fraction": relabelled,
        "storage_mb": {"ours": storage_mb(ours), "torchrl": storage_mb(theirs)},
        "threads_flag": args.threads,
        **machine_info(),
        "load_average_start": load_start,
        "load_average_end": os.getloadavg()[0],
        "wall_s": time.perf_counter() - t_start,
    }
    print(f"sample({BATCH}) from {N_EPISODES * T:.0e} transitions, median of {len(t_ours)} calls each:")
    print(
        f"  ours     {ours_ms:.3f} ms   (p10-p90 {result['ours_p10_p90_ms'][0]:.3f}-{result['ours_p10_p90_ms'][1]:.3f})"
    )
    print(
        f"  torchrl  {torchrl_ms:.3f} ms   (p10-p90 {result['torchrl_p10_p90_ms'][0]:.3f}-{result['torchrl_p10_p90_ms'][1]:.3f})"
        f"  + {result['torchrl_cache_rebuild_ms']:.2f} ms cache rebuild after each write"
    )
    print(
        f"  batch {BIG_BATCH}: ours {result['ours_ms_batch3000']:.2f} ms, torchrl {result['torchrl_ms_batch3000']:.2f} ms"
    )
    verdict = "no slower" if ours_ms <= torchrl_ms else "SLOWER"
    print(f"  ours/torchrl {result['ratio']:.2f} ({verdict}; target <= 1.0)")
    print(
        f"  storage {result['storage_mb']['ours']:.0f} MB (ours) vs {result['storage_mb']['torchrl']:.0f} MB (torchrl);"
        f" relabelled fraction {relabelled:.3f}; torch threads {torch.get_num_threads()}"
    )
    write_result(result, results_path("her_sampling", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

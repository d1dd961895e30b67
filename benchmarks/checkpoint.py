"""Checkpoint size and write time with a full 1e6-transition FetchPush replay buffer.

Writes ``benchmarks/results/checkpoint.json`` (``--quick``: ``checkpoint.quick.json``) with
``size_mb`` and ``write_s`` (plus the load time and the raw size of the stored replay tensors,
the floor any format must pay).

    python benchmarks/checkpoint.py [--quick] [--out PATH]
"""

from __future__ import annotations

import os
import tempfile
import time

import torch
from tensordict import TensorDict

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result


def main() -> None:
    args = benchmark_parser("checkpoint", __doc__, "2e5 transitions instead of 1e6", threads=None).parse_args()
    set_threads(args.threads)
    os.environ.setdefault("RL_WARNINGS", "0")
    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers import Trainer
    from vds_torchrl.trainers.checkpoint import load_checkpoint

    n_transitions = 200_000 if args.quick else 1_000_000
    cfg = compose_config(["env=fetch_push", "logger=none", f"algo.buffer_size={n_transitions}"])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp, callbacks=[])
        T, n_episodes = trainer.T, n_transitions // trainer.T
        episodes = TensorDict(
            {
                "observation": torch.randn(n_episodes, T + 1, 25),
                "achieved_goal": torch.randn(n_episodes, T + 1, 3),
                "desired_goal": torch.randn(n_episodes, T + 1, 3),
                "action": torch.rand(n_episodes, T + 1, 4),
                "is_success": torch.zeros(n_episodes, T + 1, 1, dtype=torch.bool),
            },
            batch_size=[n_episodes, T + 1],
        )
        trainer.replay.extend(episodes)
        raw_mb = sum(v.numel() * v.element_size() for v in trainer.replay._storage._storage.values(True, True)) / 2**20
        t0 = time.perf_counter()
        path = trainer.save_checkpoint()
        write_s = time.perf_counter() - t0
        size_mb = path.stat().st_size / 2**20
        t0 = time.perf_counter()
        load_checkpoint(path)
        load_s = time.perf_counter() - t0
    result = {
        "size_mb": size_mb,
        "write_s": write_s,
        "load_s": load_s,
        "replay_raw_mb": raw_mb,
        "size_over_raw": size_mb / raw_mb,
        "n_transitions": n_transitions,
        "quick": args.quick,
        **machine_info(),
    }
    print(
        f"checkpoint with {n_transitions:.0e} transitions: {size_mb:.1f} MB ({result['size_over_raw']:.2f}x the raw "
        f"replay tensors), written in {write_s:.2f} s, loaded in {load_s:.2f} s"
    )
    write_result(result, results_path("checkpoint", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

"""Cost of each algorithm preset on FetchPush in the production loop, fp32 and bf16, and the wall time
of a 250k-step run it implies (issue 15's preset search; the Baselines DDPG+HER preset in fp32 is the
reference every other figure is divided by).

For each preset x precision, a :class:`~vds_torchrl.trainers.Trainer` is built exactly as
``vds-train`` builds it (the preset's own ``env.num_envs``), its replay filled by a few collected
cycles, and then timed in alternating rounds (so that load from other processes hits all alike):

- ``update_ms``: one agent update (``Trainer.update`` of ``updates_per_round`` updates, divided),
  i.e. sampling + HER relabelling + both losses + both optimiser steps;
- ``collect_s``: one cycle's collection and storage (``Trainer.collect`` + ``Trainer.store``);
- ``cycle_s = collect_s + n_batches * update_ms``, ``env_steps_per_s``, and
  ``run_250k_h``: the hours of a 250k-step run on this schedule (warm-up and evaluation left out).

    python benchmarks/presets.py [--quick] [--threads 1]

Writes ``benchmarks/results/presets.json`` (``--quick``: ``presets.quick.json``): ``presets`` maps
``<algo>/<precision>`` to the figures above and ``ratio_vs_reference`` (env-steps/s over the
reference's); ``reference`` names it.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result

REFERENCE = "ddpg_her/fp32"
#: preset -> overrides that make it (each preset's own envs; a small buffer: capacity does not change the cost)
PRESETS: dict[str, list[str]] = {
    "ddpg_her": ["algo=ddpg_her"],
    "td3_her": ["algo=td3_her"],
    "sac_her": ["algo=sac_her"],
    "ddpg_her_fast": ["algo=ddpg_her_fast", "env.num_envs=8"],
    "ddpg_her_mrl": ["algo=ddpg_her_mrl", "env.num_envs=8"],
}
RUN_STEPS = 250_000


def make_trainer(preset: str, precision: str, run_dir: str):
    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers import Trainer

    overrides = [
        "env=fetch_push",
        *PRESETS[preset],
        "curriculum=uniform",
        "logger=none",
        "trainer.progress_bar=false",
        f"trainer.precision={precision}",
        "algo.buffer_size=100000",
        "algo.warmup_steps=0",
        "algo.random_steps=0",
    ]
    return Trainer(compose_config(overrides), run_dir, callbacks=[])


def time_round(trainer, updates: int) -> tuple[float, float]:
    """(seconds of one collect + store, seconds of one update) in one round."""
    t0 = time.perf_counter()
    trainer.store(trainer.collect())
    t1 = time.perf_counter()
    trainer.update(updates)
    return t1 - t0, (time.perf_counter() - t1) / updates


def main() -> None:
    args = benchmark_parser("presets", __doc__, "fewer rounds and updates (under a minute)").parse_args()
    set_threads(args.threads)
    rounds, updates = (2, 3) if args.quick else (5, 20)
    names = [f"{p}/{precision}" for p in PRESETS for precision in ("fp32", "bf16")]
    samples: dict[str, dict[str, list[float]]] = {n: {"collect_s": [], "update_ms": []} for n in names}
    with tempfile.TemporaryDirectory(prefix="vds_presets_") as scratch:
        trainers = {}
        for name in names:
            preset, precision = name.split("/")
            trainers[name] = make_trainer(preset, precision, str(Path(scratch) / preset / precision))
            for _ in range(2):  # a replay to sample from, and warmed-up kernels
                time_round(trainers[name], 1)
        for _ in range(rounds):
            for name, trainer in trainers.items():
                collect_s, update_s = time_round(trainer, updates)
                samples[name]["collect_s"].append(collect_s)
                samples[name]["update_ms"].append(1e3 * update_s)
        presets = {}
        for name, trainer in trainers.items():
            cfg = trainer.cfg
            steps_per_cycle = cfg.env.num_envs * cfg.env.max_episode_steps
            update_ms = statistics.median(samples[name]["update_ms"])
            collect_s = statistics.median(samples[name]["collect_s"])
            cycle_s = collect_s + cfg.algo.n_batches * update_ms / 1e3
            presets[name] = {
                "num_envs": cfg.env.num_envs,
                "hidden": cfg.algo.hidden,
                "batch_size": cfg.algo.batch_size,
                "n_batches": cfg.algo.n_batches,
                "update_ms": update_ms,
                "collect_s": collect_s,
                "cycle_s": cycle_s,
                "env_steps_per_s": steps_per_cycle / cycle_s,
                "run_250k_h": RUN_STEPS / steps_per_cycle * cycle_s / 3600,
            }
            trainer.close()
    reference = presets[REFERENCE]["env_steps_per_s"]
    for figures in presets.values():
        figures["ratio_vs_reference"] = figures["env_steps_per_s"] / reference
    result = {"env_id": "FetchPush-v4", "quick": args.quick, "rounds": rounds, "updates_per_round": updates}
    result.update({"reference": REFERENCE, "presets": presets, **machine_info()})
    for name, f in presets.items():
        print(
            f"  {name:20s} update {f['update_ms']:7.1f} ms x {f['n_batches']:3d}, collect {f['collect_s']:5.2f} s: "
            f"{f['env_steps_per_s']:6.1f} env-steps/s ({f['ratio_vs_reference']:.2f}x {REFERENCE}), "
            f"250k steps ~{f['run_250k_h']:.2f} h"
        )
    write_result(result, results_path("presets", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

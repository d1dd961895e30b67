"""What each goal curriculum costs on FetchPush-v4, beside the HER (uniform-goal) loop of the same run.

Every curriculum runs the production loop (``Trainer(cfg, callbacks=[]).train(epochs=1)``,
Baselines schedule: 2 envs, 40 DDPG updates of batch 256 per cycle) for the same cycles, in
interleaved rounds so that a load change hits all of them. Per curriculum:

* ``reset_ms``: mean wall time of its reset transform (the goal choice of one reset of both envs);
* ``cycle_ms``: its curriculum work per cycle (``observe`` of the finished episodes + ``train_cycle``),
  fits and refits included, as they fall in the measured cycles;
* ``epoch_time_ratio``: (collect + update + curriculum time) / the same for ``uniform``.

The full run measures 150 cycles per curriculum (300 episodes: the GMM teachers' first fit at
250 episodes, RIAC's first splits at 200 points, GoalGAN's first trainings, 15 KDE refits of
MEGA/OMEGA); ``--quick`` measures 3 cycles with the teachers' refit periods shrunk so that
every kind of work still happens once. VDS is measured by ``vds_overhead.py``.
Target: every curriculum here <= 1.2x a HER epoch.

    python benchmarks/curriculum_overhead.py [--quick] [--threads N] [--out PATH]
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections import defaultdict

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result

CURRICULA = ("uniform", "alp_gmm", "covar_gmm", "riac", "goal_gan", "mega", "omega")
TARGET_RATIO = 1.2
QUICK_SHRINK = [  # every kind of teacher work happens within 3 cycles (6 episodes)
    "curriculum.fit_every=4",
    "curriculum.bootstrap_episodes=2",
    "curriculum.region_max_points=4",
    "curriculum.gan_update_size=2",
    "curriculum.kde_refit_every=1",
]


def make_trainer(curriculum: str, run_dir: str, quick: bool, threads: int | None):
    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers import Trainer

    overrides = [
        "env=fetch_push",
        "algo=ddpg_her",
        f"curriculum={curriculum}",
        "logger=none",
        "device=cpu",
        "seed=0",
        "trainer.progress_bar=false",
        "trainer.n_test_rollouts=1",
        "trainer.checkpoint_every=0",
        *(QUICK_SHRINK if quick else []),
    ]
    if threads:
        overrides.append(f"trainer.num_threads={threads}")
    return Trainer(compose_config(overrides), run_dir, callbacks=[])


def instrument(trainer, seconds: dict[str, float], counts: dict[str, int]) -> None:
    """Time the curriculum's reset transform, ``observe`` and ``train_cycle`` (in place)."""

    def wrap(obj, attr: str, name: str) -> None:
        inner = getattr(obj, attr)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[name] += time.perf_counter() - t0
                counts[name] += 1

        setattr(obj, attr, timed)

    curriculum = trainer.curriculum
    transform = getattr(curriculum, "transform", None)
    if transform is not None:
        wrap(transform, "_reset", "reset")
    wrap(curriculum, "observe", "cycle")
    wrap(curriculum, "train_cycle", "cycle")


def main() -> None:
    parser = benchmark_parser("curriculum_overhead", __doc__, "3 cycles each, shrunk refit periods (under a minute)")
    args = parser.parse_args()
    os.environ.setdefault("RL_WARNINGS", "0")
    set_threads(args.threads)
    rounds, cycles = (1, 3) if args.quick else (3, 50)
    t_start, load_start = time.perf_counter(), os.getloadavg()[0]
    loop_s: dict[str, list[float]] = defaultdict(list)
    seconds = {c: defaultdict(float) for c in CURRICULA}
    counts = {c: defaultdict(int) for c in CURRICULA}
    with tempfile.TemporaryDirectory() as tmp:
        trainers = {}
        for name in CURRICULA:
            trainers[name] = make_trainer(name, os.path.join(tmp, name), args.quick, args.threads or None)
            trainers[name].n_cycles = cycles
            trainers[name].n_epochs = rounds + 1
        for name, trainer in trainers.items():  # warm-up cycle: first-call costs, a buffer past one batch
            trainer.run_cycle()
            instrument(trainer, seconds[name], counts[name])
        for _ in range(rounds):
            for name, trainer in trainers.items():
                m = trainer.train(epochs=1)[-1]
                loop_s[name].append(m["time/collect_s"] + m["time/update_s"] + m["time/curriculum_s"])
        for trainer in trainers.values():
            trainer.close()
    uniform = loop_s["uniform"]
    per = {}
    for name in CURRICULA:
        ratios = [a / b for a, b in zip(loop_s[name], uniform, strict=True)]
        n_cycles = rounds * cycles
        per[name] = {
            "epoch_time_ratio": statistics.median(ratios),
            "reset_ms": 1e3 * seconds[name]["reset"] / max(1, counts[name]["reset"]),
            "cycle_ms": 1e3 * seconds[name]["cycle"] / n_cycles,
            "loop_cycle_ms": 1e3 * sum(loop_s[name]) / n_cycles,
        }
        status = "" if name == "uniform" else f" (target <= {TARGET_RATIO})"
        print(
            f"{name:10s} epoch x{per[name]['epoch_time_ratio']:.3f}{status}  reset {per[name]['reset_ms']:7.2f} ms"
            f"  curriculum {per[name]['cycle_ms']:7.2f} ms/cycle  loop {per[name]['loop_cycle_ms']:7.1f} ms/cycle",
            flush=True,
        )
    worst = max((n for n in CURRICULA if n != "uniform"), key=lambda n: per[n]["epoch_time_ratio"])
    result = {
        "env": "FetchPush-v4",
        "quick": args.quick,
        "rounds": rounds,
        "cycles_per_round": cycles,
        "curricula": per,
        "epoch_time_ratio": {n: per[n]["epoch_time_ratio"] for n in CURRICULA},
        "worst": worst,
        "target_epoch_time_ratio": TARGET_RATIO,
        "meets_target": per[worst]["epoch_time_ratio"] <= TARGET_RATIO,
        "load_average": [load_start, os.getloadavg()[0]],
        "wall_s": time.perf_counter() - t_start,
        **machine_info(),
    }
    write_result(result, results_path("curriculum_overhead", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

"""Env steps per second of the batched pure-torch maze (one CPU thread).

For B = 1, 64 and 1024 parallel envs it times three layers: the raw dynamics
(``maze_dynamics``), the env's ``_step`` and the public ``env.step`` (torchrl
bookkeeping included), each with random actions and the goal carried in the
tensordict as in a rollout. The headline ``steps_per_s_b*`` numbers are ``env.step``.

    python benchmarks/maze_throughput.py [--quick] [--maze A]

Writes ``benchmarks/results/maze_throughput.json`` (``--quick``: ``maze_throughput.quick.json``).
"""

from __future__ import annotations

import time

import torch

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result
from vds_torchrl.envs.maze import MazeEnv, maze_dynamics
from vds_torchrl.keys import DEFAULT_KEYS

TARGET_B1024 = 1e5


def _time(fn, min_time: float, warmup: int = 20) -> float:
    """Seconds per call of ``fn``, over at least ``min_time`` seconds (best of 3 chunks)."""
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(3):
        n, t0 = 0, time.perf_counter()
        while True:
            for _ in range(20):
                fn()
            n += 20
            dt = time.perf_counter() - t0
            if dt >= min_time / 3:
                break
        best = min(best, dt / n)
    return best


def bench(maze: str, b: int, min_time: float) -> dict[str, float]:
    """Steps/s (env steps = calls x B) of the dynamics, ``_step`` and ``step`` at batch ``b``."""
    keys = DEFAULT_KEYS
    env = MazeEnv(maze, num_envs=b)
    env.set_seed(0)
    td = env.reset()
    # a pool of random actions so that sampling is not timed
    actions = torch.rand(64, b, 2) * 2 - 1
    i = 0

    def dyn() -> None:
        nonlocal i
        env._position = maze_dynamics(env._position, actions[i % 64], env._wall_flat, env._substep_k)
        i += 1

    def raw_step() -> None:
        nonlocal i
        td.set(keys.action, actions[i % 64])
        env._step(td)
        i += 1

    def full_step() -> None:
        nonlocal i
        td.set(keys.action, actions[i % 64])
        env.step(td)
        i += 1

    out = {}
    for name, fn in (("dynamics", dyn), ("_step", raw_step), ("step", full_step)):
        env.reset(td)
        out[name] = b / _time(fn, min_time)
    return out


def main() -> None:
    parser = benchmark_parser("maze_throughput", __doc__, "short timings (a few seconds)")
    parser.add_argument("--maze", default="A", choices=["A", "B", "C"])
    args = parser.parse_args()
    set_threads(args.threads)
    min_time = 0.3 if args.quick else 2.0

    result: dict[str, object] = {
        "maze": args.maze,
        "quick": args.quick,
        "threads": torch.get_num_threads(),
        **machine_info(),
    }
    detail = {}
    for b in (1, 64, 1024):
        r = bench(args.maze, b, min_time)
        detail[f"b{b}"] = r
        result[f"steps_per_s_b{b}"] = r["step"]
        print(
            f"B={b:5d}  env.step {r['step']:12.0f} steps/s   _step {r['_step']:12.0f}   "
            f"dynamics only {r['dynamics']:12.0f}"
        )
    result["target_b1024"] = TARGET_B1024
    result["ratio_vs_target"] = result["steps_per_s_b1024"] / TARGET_B1024
    result["detail"] = detail
    print(f"B=1024 vs target {TARGET_B1024:.0e}: x{result['ratio_vs_target']:.1f}")
    write_result(result, results_path("maze_throughput", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

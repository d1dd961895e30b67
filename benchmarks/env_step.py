"""Env steps per second of our robotics envs against torchrl's own wrappers (FetchPush, 2 envs).

Five ways to step ``num_envs`` FetchPush simulators with uniform random actions (drawn alike in every
variant, see :func:`uniform_policy`), each timed over whole ``env.rollout(T)`` calls (the reset
included, as in training):

- ``raw``: a plain Python loop over the gymnasium envs (the floor no wrapper can beat);
- ``ours``: :class:`RoboticsGoalEnv`, in-process (the default training env);
- ``torchrl_serial``: torchrl ``SerialEnv`` over ``GymEnv`` (what a torchrl user would write);
- ``workers``: :class:`WorkerGoalEnv` (``env.workers=true``: torchrl ``ParallelEnv`` workers);
- ``torchrl_parallel``: torchrl ``ParallelEnv`` over ``GymEnv``;
- Ant mazes (issue 16): ``raw`` against ``ours`` (:class:`AntMazeGoalEnv`) on ``AntMaze_UMaze-v5`` and
  ``AntMaze_Open-v5``, episodes of the registry's T = 500 from the fixed start cell, best of alternating rounds
  (target: ours >= 0.8 raw);
- ``collector`` against ``rollout``: the trainer's :class:`EpisodeCollector` (torchrl ``Collector``,
  one batch = one episode per env) against ``env.rollout(T, policy)``, the collection path it
  replaced, on the same env and random policy, timed in alternating rounds.

torchrl's ``GymEnv`` here keeps gymnasium's float64 and reads no ``is_success``, so it does
less than ours; the ratios are conservative. Worker figures depend on free cores: on a
2-core machine the workers compete with the main process.

    python benchmarks/env_step.py [--quick] [--num-envs 2] [--threads 1]

Writes ``benchmarks/results/env_step.json`` (``--quick``: ``env_step.quick.json``; ``ours_steps_per_s``, ``torchrl_serial_steps_per_s``,
``ratio_vs_torchrl_serial``, ``workers_steps_per_s``, ``torchrl_parallel_steps_per_s``,
``ratio_workers_vs_torchrl_parallel``, ``raw_steps_per_s``, ``ratio_vs_raw``,
``collector_steps_per_s``, ``rollout_steps_per_s``, ``collector_overhead`` = rollout / collector - 1;
the architecture issue's limit is 5%; per Ant maze ``<name>_raw_steps_per_s``, ``<name>_ours_steps_per_s``,
``<name>_ratio_vs_raw`` for ``ant_umaze`` and ``ant_open``).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import torch

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result
from vds_torchrl.envs.ant_maze import START_CELLS, AntMazeGoalEnv
from vds_torchrl.envs.registry import ENVS
from vds_torchrl.envs.robotics import RoboticsGoalEnv, _register_robotics
from vds_torchrl.envs.workers import WorkerGoalEnv

ENV_ID = "FetchPush-v4"
T = 50


def _gym_env():
    from torchrl.envs import GymEnv

    _register_robotics()
    return GymEnv(ENV_ID)


def uniform_policy(env):
    """Uniform random actions drawn as cheaply as the raw loop's ``rng.uniform``.

    ``env.rollout`` without a policy draws through torchrl's generic ``action_spec.rand()`` (~60 us a
    step here), which is no part of stepping an env; training acts with the actor instead.
    """
    low, high = env.action_spec.space.low, env.action_spec.space.high
    key = env.action_key

    def act(td):
        return td.set(key, torch.rand(low.shape) * (high - low) + low)

    return act


def time_rollouts(env, episodes: int, t: int = T) -> float:
    """Env steps per second over ``episodes`` rollouts of ``t`` steps (after one warm-up rollout)."""
    policy = uniform_policy(env)
    env.rollout(t, policy, break_when_any_done=False)
    t0 = time.perf_counter()
    for _ in range(episodes):
        td = env.rollout(t, policy, break_when_any_done=False)
    dt = time.perf_counter() - t0
    return episodes * td.numel() / dt


def time_collector_vs_rollout(num_envs: int, episodes: int, rounds: int = 8) -> tuple[float, float]:
    """Env steps per second of the trainer's collector and of ``env.rollout``, fastest of alternating rounds."""
    from torchrl.envs.utils import RandomPolicy

    from vds_torchrl.trainers.collector import EpisodeCollector

    env = RoboticsGoalEnv(ENV_ID, num_envs=num_envs)
    env.set_seed(0)
    policy = RandomPolicy(env.full_action_spec)
    collector = EpisodeCollector(env, policy, T)
    collector.collect()  # warm-up, builds the torchrl collector
    env.rollout(T, policy, break_when_any_done=False)
    spent: dict[str, list[float]] = {"collector": [], "rollout": []}
    per_round = max(1, episodes // rounds)
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(per_round):
            collector.collect()
        t1 = time.perf_counter()
        for _ in range(per_round):
            env.rollout(T, policy, break_when_any_done=False)
        spent["collector"].append(t1 - t0)
        spent["rollout"].append(time.perf_counter() - t1)
    collector.shutdown()
    env.close()
    steps = per_round * T * num_envs  # per round; the fastest round of each (see time_ant_mazes)
    return steps / min(spent["collector"]), steps / min(spent["rollout"])


def raw_loop(num_envs: int, env_id: str = ENV_ID, t: int = T, **make_kwargs):
    """A plain loop over unwrapped gymnasium envs (random actions); Ant mazes reset in their start cell.

    Returns ``run(episodes) -> seconds`` over the same envs, so that it can alternate with another variant.
    """
    _register_robotics()
    envs = [gym.make(env_id, **make_kwargs).unwrapped for _ in range(num_envs)]
    options = {"reset_cell": np.asarray(START_CELLS[env_id])} if env_id in START_CELLS else None
    rng = np.random.default_rng(0)
    act_dim = envs[0].action_space.shape[0]
    for i, e in enumerate(envs):
        e.reset(seed=i)

    def run(episodes: int) -> float:
        t0 = time.perf_counter()
        for _ in range(episodes):
            for e in envs:
                e.reset(options=options)
            for _ in range(t):
                for e in envs:
                    e.step(rng.uniform(-1, 1, act_dim))
        return time.perf_counter() - t0

    return run


def time_raw(num_envs: int, episodes: int, env_id: str = ENV_ID, t: int = T, **make_kwargs) -> float:
    """Env steps per second of :func:`raw_loop` over ``episodes`` episodes."""
    return episodes * t * num_envs / raw_loop(num_envs, env_id, t, **make_kwargs)(episodes)


def time_ant_mazes(num_envs: int, rounds: int) -> dict[str, float]:
    """Raw gymnasium loop against :class:`AntMazeGoalEnv` on both Ant mazes, T of the registry.

    One episode of each per round, alternating; each variant's figure is its fastest round (timeit's
    convention: on a shared machine the slower rounds measure the neighbours' load, not the code; the
    mean over rounds moved the ratio by +-0.07 between runs of the same code).
    """
    out = {}
    for name in ("ant_umaze", "ant_open"):
        spec = ENVS[name]
        t = spec.max_episode_steps
        raw = raw_loop(num_envs, spec.id, t, continuing_task=True, reset_target=False)
        ours = AntMazeGoalEnv(spec.id, num_envs=num_envs, max_episode_steps=t)
        ours.set_seed(0)
        policy = uniform_policy(ours)
        raw(1), ours.rollout(t, policy, break_when_any_done=False)  # warm-up
        spent: dict[str, list[float]] = {"raw": [], "ours": []}
        for _ in range(rounds):
            spent["raw"].append(raw(1))
            t0 = time.perf_counter()
            ours.rollout(t, policy, break_when_any_done=False)
            spent["ours"].append(time.perf_counter() - t0)
        ours.close()
        for variant, seconds in spent.items():
            out[f"{name}_{variant}_steps_per_s"] = t * num_envs / min(seconds)
        out[f"{name}_ratio_vs_raw"] = out[f"{name}_ours_steps_per_s"] / out[f"{name}_raw_steps_per_s"]
    return out


def main() -> None:
    parser = benchmark_parser("env_step", __doc__, "fewer episodes (under a minute)")
    parser.add_argument("--num-envs", type=int, default=2)
    args = parser.parse_args()
    set_threads(args.threads)
    from torchrl.envs import ParallelEnv, SerialEnv

    episodes = 4 if args.quick else 20
    n = args.num_envs
    result: dict[str, object] = {"env_id": ENV_ID, "num_envs": n, "episodes": episodes, "quick": args.quick}
    result["raw_steps_per_s"] = time_raw(n, episodes)
    ours = RoboticsGoalEnv(ENV_ID, num_envs=n)
    ours.set_seed(0)
    result["ours_steps_per_s"] = time_rollouts(ours, episodes)
    serial = SerialEnv(n, _gym_env)
    serial.set_seed(0)
    result["torchrl_serial_steps_per_s"] = time_rollouts(serial, episodes)
    for env in (ours, serial):
        env.close()
    workers = WorkerGoalEnv(ENV_ID, num_envs=n)
    workers.set_seed(0)
    result["workers_steps_per_s"] = time_rollouts(workers, episodes)
    workers.close()
    parallel = ParallelEnv(n, _gym_env)
    parallel.set_seed(0)
    result["torchrl_parallel_steps_per_s"] = time_rollouts(parallel, episodes)
    parallel.close()

    result.update(time_ant_mazes(n, 3 if args.quick else 10))
    result["collector_steps_per_s"], result["rollout_steps_per_s"] = time_collector_vs_rollout(n, 2 * episodes)
    result["collector_overhead"] = result["rollout_steps_per_s"] / result["collector_steps_per_s"] - 1.0
    result["ratio_vs_torchrl_serial"] = result["ours_steps_per_s"] / result["torchrl_serial_steps_per_s"]
    result["ratio_workers_vs_torchrl_parallel"] = result["workers_steps_per_s"] / result["torchrl_parallel_steps_per_s"]
    result["ratio_vs_raw"] = result["ours_steps_per_s"] / result["raw_steps_per_s"]
    result.update(machine_info())
    for name in ("raw", "ours", "torchrl_serial", "workers", "torchrl_parallel", "collector", "rollout"):
        print(f"  {name:17s} {result[f'{name}_steps_per_s']:8.0f} env-steps/s")
    print(
        f"  ours / torchrl SerialEnv(GymEnv) {result['ratio_vs_torchrl_serial']:.2f}x; "
        f"workers / torchrl ParallelEnv(GymEnv) {result['ratio_workers_vs_torchrl_parallel']:.2f}x; "
        f"ours / raw loop {result['ratio_vs_raw']:.2f}; "
        f"collector vs env.rollout: {100 * result['collector_overhead']:+.1f}% time (limit +5%)"
    )
    for name in ("ant_umaze", "ant_open"):
        print(
            f"  {name}: raw {result[f'{name}_raw_steps_per_s']:.0f}, ours {result[f'{name}_ours_steps_per_s']:.0f} "
            f"env-steps/s, ours / raw {result[f'{name}_ratio_vs_raw']:.2f} (target >= 0.8)"
        )
    write_result(result, results_path("env_step", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()

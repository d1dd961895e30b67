"""Mutation check: each mutant below must make a default-suite test fail.

Run from the repository root: ``.venv/bin/python tests/mutants.py`` (or ``-k NAME`` for some).
For the unmutated code and then for each mutant it starts a fresh interpreter that patches the
production code in memory (nothing on disk changes), runs the mutant's test files with pytest's
default options (``-m 'not slow'``) and reports the failed tests. Exit code 0 only when the
unmutated run passes and every mutant fails at least one test (a collection or patch error
counts as *not* caught). pytest never collects this file (``test_*.py`` is its naming rule).

Internally: ``python tests/mutants.py --run NAME RESULT.json PYTEST_ARGS...`` is one such run.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HER_TESTS = "tests/replay/test_her.py"
EXPLORATION_TESTS = "tests/modules/test_exploration.py"
ANT_TESTS = "tests/envs/test_ant_maze.py"
ROBOTICS_TESTS = "tests/envs/test_robotics_env.py"
OVERLAP_TESTS = "tests/trainers/test_overlap.py"


def _recompiled(func, label: str, edits: list[tuple[str, str]]):
    """``func`` recompiled from its source with each ``old`` replaced by ``new`` (each must occur once)."""
    source = textwrap.dedent(inspect.getsource(func))
    for old, new in edits:
        if source.count(old) != 1:
            raise RuntimeError(f"mutant does not apply: {old!r} occurs {source.count(old)} times in {label}")
        source = source.replace(old, new)
    namespace: dict = {}
    exec(compile(source, f"<mutant of {label}>", "exec"), func.__globals__, namespace)
    return namespace[func.__name__]


def replace_in_method(cls, name: str, edits: list[tuple[str, str]]) -> None:
    """Recompile ``cls.name`` from its source with each ``old`` replaced by ``new`` (each must occur once)."""
    attr = inspect.getattr_static(cls, name)
    func = attr.__func__ if isinstance(attr, classmethod | staticmethod) else attr
    setattr(cls, name, _recompiled(func, f"{cls.__name__}.{name}", edits))


def replace_in_function(module, name: str, edits: list[tuple[str, str]]) -> None:
    """The same for the module-level function ``module.name`` (callers look it up at call time)."""
    setattr(module, name, _recompiled(getattr(module, name), f"{module.__name__}.{name}", edits))


def future_offset_cubed() -> None:
    from vds_torchrl.replay.her import FutureGoalSampler

    replace_in_method(
        FutureGoalSampler,
        "draw",
        [(") * (T - t)).long()", ") ** 3 * (T - t)).long()")],  # offset = (rand ** 3 * (T - t)).long()
    )


def reward_from_ag_t() -> None:
    from vds_torchrl.replay.her import HindsightRelabel

    replace_in_method(
        HindsightRelabel,
        "relabel",
        [("reward = self.family.reward(next_ag, goal)", "reward = self.family.reward(ag[:, CURRENT], goal)")],
    )


def exploration_swapped_in_forward() -> None:
    """The module uses random_eps as the noise scale and noise_eps as the random-action share."""
    from vds_torchrl.modules.exploration import EpsilonGaussianExploration

    replace_in_method(
        EpsilonGaussianExploration,
        "forward",
        [
            ("self.noise_eps * self.max_action", "self.random_eps * self.max_action"),
            ("< self.random_eps", "< self.noise_eps"),
        ],
    )


def exploration_swapped_defaults() -> None:
    """``__init__(max_action, noise_eps=0.3, random_eps=0.2, ...)``."""
    from vds_torchrl.modules.exploration import EpsilonGaussianExploration

    init = EpsilonGaussianExploration.__init__
    names = list(inspect.signature(init).parameters)
    defaults = list(init.__defaults__)
    first = len(names) - len(defaults)  # index in names of the first defaulted parameter
    i, j = names.index("noise_eps") - first, names.index("random_eps") - first
    if (defaults[i], defaults[j]) != (0.2, 0.3):
        raise RuntimeError(f"mutant does not apply: defaults are {init.__defaults__}")
    defaults[i], defaults[j] = defaults[j], defaults[i]
    init.__defaults__ = tuple(defaults)


def exploration_swapped_at_agent() -> None:
    """``DDPGAgent.from_parts`` passes cfg's random_eps as noise_eps and noise_eps as random_eps."""
    from vds_torchrl.algorithms.ddpg import DDPGAgent

    replace_in_method(
        DDPGAgent,
        "from_parts",
        [
            (
                "EpsilonGaussianExploration(max_u, algo.exploration.noise_eps, algo.exploration.random_eps, keys)",
                "EpsilonGaussianExploration(max_u, algo.exploration.random_eps, algo.exploration.noise_eps, keys)",
            )
        ],
    )


def ant_without_position() -> None:
    """The Ant's policy observation drops its (x, y) again (the env's own observation lacks it)."""
    from vds_torchrl.envs.ant_maze import AntMazeGoalEnv

    AntMazeGoalEnv.observe_achieved_goal = False


def ant_marker_not_moved() -> None:
    """An injected goal reaches the simulator's reward but not its target marker."""
    from vds_torchrl.envs.ant_maze import AntMazeGoalEnv

    replace_in_method(AntMazeGoalEnv, "_set_simulator_goal", [("sim.update_target_site_pos()", "pass")])


def env_copies_seeded_seed_plus_i() -> None:
    """Copy i seeded with seed + i: run seed 1's first copy replays run seed 0's second."""
    from vds_torchrl.envs.robotics import RoboticsGoalEnv

    replace_in_method(RoboticsGoalEnv, "_set_seed", [("seed_generator(copy_seed)", "copy_seed + 1")])


def env_goal_cache_kept_over_reset() -> None:
    """The sims' goal cache is not refreshed at a reset: a goal injected again after it is skipped."""
    from vds_torchrl.envs.robotics import RoboticsGoalEnv

    replace_in_method(RoboticsGoalEnv, "_reset", [("self._sim_goals[i] = sim.goal", "pass")])


def ant_lean_step_reward_zero_one() -> None:
    """The lean Ant step returns the env's 0/1 reward, not the project's -1/0."""
    from vds_torchrl.envs.ant_maze import AntMazeGoalEnv

    replace_in_method(AntMazeGoalEnv, "_step_simulator", [("float(success) - 1.0, success", "float(success), success")])


def overlap_checkpoint_drops_episodes_in_flight() -> None:
    """A checkpoint of an overlap run forgets the episodes the worker stepped for the next cycle."""
    from vds_torchrl.trainers.overlap import OverlappedCollector

    replace_in_method(
        OverlappedCollector,
        "state_dict",
        [("None if self._ready is None else self._ready.cpu().to_dict()", "None")],
    )


def overlap_worker_keeps_the_parent_end() -> None:
    """The forked collector process keeps its copy of the main process's pipe end (never sees it exit)."""
    import vds_torchrl.trainers.overlap as overlap

    replace_in_function(overlap, "_worker_main", [("    parent_end.close()", "    pass")])


# name -> (patch, test files run against it); "none" is the unmutated code, which must pass
MUTANTS = {
    "none": (lambda: None, [HER_TESTS, EXPLORATION_TESTS, ANT_TESTS, ROBOTICS_TESTS, OVERLAP_TESTS]),
    "future-offset-rand**3": (future_offset_cubed, [HER_TESTS]),
    "reward-from-ag_t": (reward_from_ag_t, [HER_TESTS]),
    "exploration-swapped-in-forward": (exploration_swapped_in_forward, [EXPLORATION_TESTS]),
    "exploration-swapped-defaults": (exploration_swapped_defaults, [EXPLORATION_TESTS]),
    "exploration-swapped-at-agent": (exploration_swapped_at_agent, [EXPLORATION_TESTS]),
    "ant-without-position": (ant_without_position, [ANT_TESTS]),
    "ant-marker-not-moved": (ant_marker_not_moved, [ANT_TESTS]),
    "env-copies-seeded-seed-plus-i": (
        env_copies_seeded_seed_plus_i,
        [ROBOTICS_TESTS + "::test_run_seeds_never_share_an_env_stream"],  # in-process: workers hang patched
    ),
    "ant-lean-step-reward-0-1": (ant_lean_step_reward_zero_one, [ANT_TESTS]),
    "overlap-checkpoint-drops-episodes-in-flight": (overlap_checkpoint_drops_episodes_in_flight, [OVERLAP_TESTS]),
    "overlap-worker-keeps-the-parent-end": (overlap_worker_keeps_the_parent_end, [OVERLAP_TESTS]),
    "env-goal-cache-kept-over-reset": (
        env_goal_cache_kept_over_reset,
        [ROBOTICS_TESTS + "::test_a_goal_injected_again_after_a_reset_reaches_the_simulator"],
    ),
}


class Recorder:
    """pytest plugin: outcome of every test, with the first line of each failure's message."""

    def __init__(self) -> None:
        self.passed: list[str] = []
        self.failed: dict[str, str] = {}

    def pytest_runtest_logreport(self, report) -> None:
        if report.failed:
            crash = getattr(report.longrepr, "reprcrash", None)
            message = (str(crash.message).splitlines() or [""])[0] if crash is not None else str(report.longrepr)[:300]
            self.failed.setdefault(report.nodeid, f"[{report.when}] {message}")
        elif report.when == "call" and report.passed:
            self.passed.append(report.nodeid)


def run_one(name: str, result_path: str, pytest_args: list[str]) -> int:
    """In the child: patch, run pytest, write the outcome."""
    import pytest

    outcome = {"patch_error": None, "exit_code": None, "passed": [], "failed": {}}
    try:
        MUTANTS[name][0]()
    except Exception as exc:  # a mutant that no longer applies must show up, not pass silently
        outcome["patch_error"] = f"{type(exc).__name__}: {exc}"
    else:
        recorder = Recorder()
        outcome["exit_code"] = int(pytest.main(pytest_args, plugins=[recorder]))
        outcome["passed"], outcome["failed"] = recorder.passed, recorder.failed
    Path(result_path).write_text(json.dumps(outcome))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-k", dest="only", action="append", help="run only these mutants (repeatable)")
    parser.add_argument("-v", action="store_true", help="show pytest's output")
    args = parser.parse_args()
    names = [n for n in MUTANTS if n == "none" or not args.only or n in args.only]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            files = MUTANTS[name][1]
            result = Path(tmp) / f"{len(os.listdir(tmp))}.json"
            pytest_args = [*files, "-q", "-n", "0"]  # in this process: xdist workers would not see the patch
            cmd = [sys.executable, __file__, "--run", name, str(result), *pytest_args]
            proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=not args.v, text=True)
            if not result.exists():
                print(f"{name}: the child crashed (rc {proc.returncode})\n{proc.stderr if proc.stderr else ''}")
                all_ok = False
                continue
            out = json.loads(result.read_text())
            if out["patch_error"]:
                ok, verdict = False, f"NOT APPLIED ({out['patch_error']})"
            elif name == "none":
                ok = out["exit_code"] == 0 and not out["failed"]
                verdict = "all pass" if ok else "FAILS on the unmutated code"
            else:
                # exit code 1: tests ran and some failed (2+: interrupted, usage or collection errors)
                ok = out["exit_code"] == 1 and bool(out["failed"])
                verdict = "caught" if ok else f"SURVIVED (pytest exit code {out['exit_code']})"
            all_ok &= ok
            n_failed, n_run = len(out["failed"]), len(out["passed"]) + len(out["failed"])
            print(f"{name}: {verdict}: {n_failed} of {n_run} tests failed in {', '.join(files)}")
            for nodeid, message in out["failed"].items():
                print(f"    FAILED {nodeid}\n        {message[:300]}")
    print("every mutant is caught" if all_ok else "SOME MUTANT SURVIVED or the baseline fails")
    return 0 if all_ok else 1


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--run":
        sys.exit(run_one(sys.argv[2], sys.argv[3], sys.argv[4:]))
    sys.exit(main())

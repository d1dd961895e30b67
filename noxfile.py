"""nox sessions: tests (default suite), slow (learning checks), lint, bench, reproduce."""

from __future__ import annotations

import os

import nox

nox.options.sessions = ["lint", "tests"]
nox.options.default_venv_backend = "venv"
INSTALL = ["-e", ".[cpu,dev]"]


@nox.session
def tests(session: nox.Session) -> None:
    """Default suite (under 15 minutes on 2 cores)."""
    session.install(*INSTALL)
    session.run("pytest", *session.posargs, env={"RL_WARNINGS": "0"})


@nox.session
def slow(session: nox.Session) -> None:
    """Long learning checks (FetchPush HER to 250k steps, VDS curves, mazes)."""
    session.install(*INSTALL)
    # -n 0: one check at a time, as each one's stage already runs two runs side by side
    session.run("pytest", "-m", "slow", "-n", "0", "-s", *session.posargs, env={"RL_WARNINGS": "0"})


@nox.session
def lint(session: nox.Session) -> None:
    """ruff lint and format check."""
    session.install("ruff")
    session.run("ruff", "check", "src", "tests", "benchmarks", "noxfile.py")
    session.run("ruff", "format", "--check", "src", "tests", "benchmarks", "noxfile.py")


@nox.session
def bench(session: nox.Session) -> None:
    """All benchmarks in --quick mode, written to benchmarks/results/<name>.quick.json.

    The committed full-run figures (<name>.json) are left alone; pass `-- --full` to rerun
    those instead.
    """
    session.install("-e", ".[cpu,dev,bench]")
    quick = [] if "--full" in session.posargs else ["--quick"]
    for script in (
        "throughput",
        "her_sampling",
        "vds_overhead",
        "curriculum_overhead",
        "maze_throughput",
        "env_step",
        "checkpoint",
        "presets",
        "ddpg_loss",
    ):
        path = f"benchmarks/{script}.py"
        if os.path.exists(path):
            session.run("python", path, *quick, env={"RL_WARNINGS": "0"})


@nox.session
def reproduce(session: nox.Session) -> None:
    """Run (or resume) a results stage and regenerate its page: `nox -s reproduce -- <stage> [--jobs 2]`."""
    session.install(*INSTALL)
    session.run("vds-reproduce", *session.posargs, env={"RL_WARNINGS": "0", "OMP_NUM_THREADS": "1"})

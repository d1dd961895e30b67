"""Every benchmark script takes the shared options (``--quick``, ``--out``, ``--threads``) of
``benchmarks/_common.benchmark_parser``, so ``nox -s bench`` and the README's commands work on all."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_benchmark_offers_the_shared_options(script):
    out = subprocess.run(
        [sys.executable, script, "--help"], cwd=BENCHMARKS, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    for option in ("--quick", "--out", "--threads"):
        assert option in out.stdout, f"{script} lacks {option}"
    assert f"results/{script.removesuffix('.py')}[.quick].json" in out.stdout.replace("\n", "")

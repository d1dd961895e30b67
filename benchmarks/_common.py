"""Shared by the benchmark scripts: where a result goes, and what it was measured on.

``--quick`` runs write ``benchmarks/results/<name>.quick.json`` (not committed), so that they
never replace the committed full-run ``<name>.json``; a quick run also refuses to overwrite,
through an explicit ``--out``, a file that holds a full run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry

from vds_torchrl.machine import machine_info  # noqa: F401 (the scripts import it from here)

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def results_path(name: str, quick: bool, out: str | os.PathLike | None = None) -> Path:
    """``out`` when given, else ``results/<name>.quick.json`` for ``--quick`` and ``results/<name>.json``."""
    if out is not None:
        return Path(out)
    return RESULTS_DIR / (f"{name}.quick.json" if quick else f"{name}.json")


def benchmark_parser(name: str, doc: str | None, quick_help: str, threads: int | None = 1) -> argparse.ArgumentParser:
    """The options every benchmark has: ``--quick`` (``quick_help`` says what it shrinks; under a minute, same
    keys), ``--out`` (default ``results/<name>[.quick].json``) and ``--threads`` (default ``threads``; 0 or
    None: torch's own default). Apply ``--threads`` with :func:`set_threads`."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help=quick_help)
    kept = f"default {threads}" if threads else "default: torch's own"
    parser.add_argument(
        "--threads", type=int, default=threads, help=f"torch.set_num_threads ({kept}; 0 keeps torch's default)"
    )
    parser.add_argument("--out", type=Path, default=None, help=f"default: results/{name}[.quick].json")
    return parser


def set_threads(threads: int | None) -> None:
    """``torch.set_num_threads(threads)`` unless ``threads`` is 0 or None (torch's default)."""
    if threads:
        torch.set_num_threads(threads)


def _holds_full_run(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("quick") is False
    except (OSError, ValueError, AttributeError):
        return False


def write_result(result: dict, path: Path, quick: bool) -> Path:
    """Write ``result`` as JSON to ``path``; a quick run never overwrites a full run's file."""
    if quick and _holds_full_run(path):
        raise SystemExit(
            f"refusing to write --quick results over the full-run figures in {path}; "
            "leave --out out (quick runs go to <name>.quick.json) or name another file"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")
    return path


def gemm_flops_per_s(dtype: torch.dtype, device: str = "cpu", n: int = 2048, reps: int = 10) -> float:
    """Measured rate of a large square matrix product in ``dtype`` (the FLOP rooflines' ceiling)."""
    a = torch.randn(n, n, device=device, dtype=dtype)
    b = torch.randn(n, n, device=device, dtype=dtype)
    for _ in range(2):
        a @ b
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        a @ b
        if device != "cpu":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n**3 / best


def gemm_rates(device: str = "cpu", reps: int = 10) -> dict[str, float]:
    """``{"fp32": FLOP/s, "bf16": FLOP/s}`` of :func:`gemm_flops_per_s` on ``device``, best of ``reps``.

    Emulated bf16 (no AMX/AVX512-BF16) runs a 2048^3 product for minutes: a 512^3 one gives its rate.
    """
    from vds_torchrl.modules.precision import bf16_is_fast

    bf16_size = {"reps": reps} if bf16_is_fast(torch.device(device)) else {"n": 512, "reps": min(reps, 3)}
    return {
        "fp32": gemm_flops_per_s(torch.float32, device, reps=reps),
        "bf16": gemm_flops_per_s(torch.bfloat16, device, **bf16_size),
    }


class _MatmulFlops(TorchDispatchMode):
    """Sums torch's own FLOP formulas (``torch.utils.flop_counter``) over the aten ops that run inside it."""

    def __init__(self) -> None:
        super().__init__()
        self.flops = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        formula = flop_registry.get(func._overloadpacket)
        if formula is not None:
            self.flops += formula(*args, **kwargs, out_val=out)
        return out


def count_matmul_flops(fn: Callable[[], object]) -> int:
    """FLOPs of the matrix products (mm, addmm, bmm, ...) that ``fn()`` runs, forward and backward alike.

    Counted on the production code path as it executes, vmapped ensembles included. Our own dispatch mode
    because ``FlopCounterMode``'s module tracker tests modules for truth, which tensordict's modules refuse.
    """
    with _MatmulFlops() as counter:
        fn()
    return counter.flops

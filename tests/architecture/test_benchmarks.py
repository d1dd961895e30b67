"""Every benchmark script takes the shared options (``--quick``, ``--out``, ``--threads``) of
``benchmarks/_common.benchmark_parser``, so ``nox -s bench`` and the README's commands work on all."""

from __future__ import annotations

import importlib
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


def _benchmark_module(name: str):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCHMARKS))


def test_matmul_flop_count_covers_forward_and_both_backward_products():
    import torch

    common = _benchmark_module("_common")
    layer, x = torch.nn.Linear(30, 20), torch.randn(8, 30, requires_grad=True)
    # forward, weight gradient and input gradient: 2 * B * in * out each
    assert common.count_matmul_flops(lambda: layer(x).sum().backward()) == 3 * 2 * 8 * 30 * 20
    x.requires_grad_(False)  # the first layer of a network: no input gradient
    assert common.count_matmul_flops(lambda: layer(x).sum().backward()) == 2 * 2 * 8 * 30 * 20


def test_flop_roofline_bound_of_the_vds_epoch_ratio():
    vds_overhead = _benchmark_module("vds_overhead")
    epochs = {  # 0.1 s of collection, 40 x 1 GFLOP of DDPG and 100 x 4 GFLOP of ensemble updates per cycle
        "update_gflop": {"ddpg": 1.0, "n_ddpg": 40, "paper": 4.0, "n_paper": 100, "light": 1.0, "n_light": 40},
        "cycle_parts_s_median": {"uniform": {"collect": 0.1}},
        "test_rollout_s": 0.0,
    }
    bound = vds_overhead.flop_roofline_ratios(epochs, proposal_gflop=0.0, gflops_per_s=400.0)
    # one core: (0.1 + 0.1 + 1.0) / (0.1 + 0.1) and (0.1 + 0.1 + 0.1) / 0.2
    assert bound["epoch_time_ratio_paper_serial"] == pytest.approx(6.0)
    assert bound["epoch_time_ratio_light_serial"] == pytest.approx(1.5)
    # two cores: HER's cycle is its longest piece (0.1 s); VDS's is the 1 s ensemble, or half of 0.3 s
    assert bound["epoch_time_ratio_paper_two_cores"] == pytest.approx(10.0)
    assert bound["epoch_time_ratio_light_two_cores"] == pytest.approx(1.5)

    # the GEMM rate at which the one-core ratio meets a target: (400 - 40) / 0.1 GFLOP/s gives exactly 2
    needed = vds_overhead.gemm_rate_needed(epochs, 0.0, "paper", 2.0)
    assert needed == pytest.approx(3600.0)
    at_needed = vds_overhead.flop_roofline_ratios(epochs, proposal_gflop=0.0, gflops_per_s=needed)
    assert at_needed["epoch_time_ratio_paper_serial"] == pytest.approx(2.0)


def test_member_std_mean_benchmark_times_ours_beside_torch():
    import torch

    timed = _benchmark_module("vds_overhead").bench_member_std_mean(torch.randn(3, 2, 50), n_calls=2)
    assert set(timed) == {"ours", "torch_std_mean", "ratio"} and timed["ours"] > 0 and timed["torch_std_mean"] > 0
    assert timed["ratio"] == timed["ours"] / timed["torch_std_mean"]

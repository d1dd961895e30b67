"""What a run's speed and precision depend on: the torch build, the CPU kernels it uses, cores, threads.

Shared by the runs (``run_info.jsonl``, :class:`~vds_torchrl.trainers.callbacks.RunRecord`) and the
benchmarks (every result JSON), so both describe a machine with the same keys.
"""

from __future__ import annotations

import os
import platform

import torch


def machine_info() -> dict[str, object]:
    """torch version, CPU capability (``AVX2``, ``AVX512``, ...), CPU count, torch threads, architecture, Python."""
    return {
        "torch": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "machine": platform.machine(),
        "python": platform.python_version(),
    }

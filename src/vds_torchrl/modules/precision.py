"""Mixed precision: bf16 autocast for network forward/backward, fp32 everywhere else.

Master weights, optimizer state, normalisers and every loss reduction stay fp32: autocast only
lowers the matrix products inside the networks, whose outputs (Q values, actions) are cast back
to fp32 by the networks themselves (:mod:`vds_torchrl.modules.networks`).
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

import torch

log = logging.getLogger("vds_torchrl")


def bf16_is_fast(device: torch.device) -> bool:
    """A CUDA GPU with bf16 tensor cores (compute capability 8.0, Ampere, or later), or a CPU with AMX or
    AVX512-BF16: where torch's bf16 GEMMs beat fp32 (a V100 or T4 has no bf16 matrix units)."""
    if device.type == "cuda":
        return torch.cuda.get_device_capability(device) >= (8, 0)
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()) or bool(
        getattr(cpu, "_is_avx512_bf16_supported", lambda: False)()
    )


@dataclass(frozen=True)
class Autocast:
    """Where and in which dtype the networks run; ``dtype=None`` is plain fp32."""

    device_type: str = "cpu"
    dtype: torch.dtype | None = None

    def __call__(self):
        if self.dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)

    @property
    def name(self) -> str:
        return "fp32" if self.dtype is None else "bf16"


def resolve_precision(precision: str, device: torch.device) -> Autocast:
    """``trainer.precision`` (fp32 | bf16 | auto) on ``device`` -> the :class:`Autocast` to use."""
    precision = str(precision)  # a Precision member prints as its value
    if precision == "bf16" and not bf16_is_fast(device):
        if device.type == "cuda":
            log.warning(
                "trainer.precision=bf16 on a GPU of compute capability %s (bf16 tensor cores need 8.0): "
                "likely slower than fp32; trainer.precision=auto picks fp32 there",
                ".".join(map(str, torch.cuda.get_device_capability(device))),
            )
        else:  # measured on an AVX2-only CPU (benchmarks/presets.py): bf16 updates 10-20x slower than fp32
            log.warning(
                "trainer.precision=bf16 on a CPU without AMX or AVX512-BF16 (%s): torch emulates bf16 there, "
                "10-20x slower than fp32 in our updates; trainer.precision=auto picks the faster one",
                torch.backends.cpu.get_cpu_capability(),
            )
    bf16 = precision == "bf16" or (precision == "auto" and bf16_is_fast(device))
    return Autocast(device.type, torch.bfloat16 if bf16 else None)


#: plain fp32 (the default of every component)
FP32 = Autocast()

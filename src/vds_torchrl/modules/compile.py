"""``trainer.compile``: loss forwards as ``torch.compile`` graphs, with eager as the fallback.

What is compiled is a loss module's forward (networks, targets, reductions); AOTAutograd
compiles its backward with it. The optimiser steps stay torch's fused Adam, which compiling
did not speed up on CPU. On CUDA the graphs are captured as CUDA graphs
(``mode="reduce-overhead"``), whose outputs live in reused buffers, so callers clone what
they keep past the next call (:func:`keep`).

If compiling fails (no C++ compiler, an unsupported op, a torch bug) the run continues eager
after one warning: a loss forward mutates nothing, so re-running it eagerly is exact.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import torch

log = logging.getLogger(__name__)


class CompiledOrEager:
    """Call ``fn`` through ``torch.compile`` when ``enabled``; eager after a failed compile.

    Args:
        fn: a side-effect-free function (a loss module's forward).
        enabled: ``trainer.compile``.
        device: where it runs (CUDA: CUDA graphs via ``mode="reduce-overhead"``).
        name: used in the fallback warning.
    """

    def __init__(self, fn: Callable, enabled: bool, device: torch.device, name: str) -> None:
        self.fn, self.name = fn, name
        self.compiled: Callable | None = None
        if enabled:
            mode = "reduce-overhead" if torch.device(device).type == "cuda" else None
            self.compiled = torch.compile(fn, mode=mode, dynamic=False)

    @property
    def is_compiled(self) -> bool:
        """True while calls go through the compiled graph (False: eager, by choice or after a fallback)."""
        return self.compiled is not None

    def __call__(self, *args, **kwargs):
        if self.compiled is not None:
            try:
                return self.compiled(*args, **kwargs)
            except Exception as err:  # noqa: BLE001 - any compile failure: eager is the tested fallback
                first_line = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
                log.warning(
                    "%s: torch.compile failed (%s: %s); continuing eager", self.name, type(err).__name__, first_line
                )
                self.compiled = None
        return self.fn(*args, **kwargs)


def keep(tensor: torch.Tensor, compiled: bool) -> torch.Tensor:
    """A detached value safe to keep past the next compiled call (CUDA graphs reuse output buffers)."""
    tensor = tensor.detach()
    return tensor.clone() if compiled else tensor

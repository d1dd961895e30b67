"""The training loop, its builders, callbacks, collector, checkpoints and metrics."""

from vds_torchrl.trainers.callbacks import Callback, Interrupted
from vds_torchrl.trainers.loop import NonFiniteError, Trainer

__all__ = ["Callback", "Interrupted", "NonFiniteError", "Trainer"]

"""A run's checkpoint state: the layout of ``checkpoint.pt`` (checkpoint-v1; ``trainer.overlap`` runs add
``collector``: episodes in flight and the collector process's noise stream, since 2026-12-22 outside ``rng``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from omegaconf import OmegaConf

from vds_torchrl.trainers.checkpoint import CheckpointError, rng_state, set_rng_state


@dataclass
class EpochProgress:
    """Accumulators of the epoch in progress (checkpointed, so a stopped epoch can continue)."""

    cycle: int = 0
    train_success: list = field(default_factory=list)
    sums: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    elapsed_before: float = 0.0

    def add(self, prefix: str, values: dict[str, float], count: int) -> None:
        """Add the means of ``count`` values per key (the epoch mean weighs every update alike)."""
        for key, value in values.items():
            name = f"{prefix}/{key}"
            self.sums[name] = self.sums.get(name, 0.0) + float(value) * count
            self.counts[name] = self.counts.get(name, 0) + count

    def add_time(self, key: str, seconds: float) -> None:
        self.times[key] = self.times.get(key, 0.0) + seconds

    def state_dict(self) -> dict:
        return {
            "cycle": self.cycle,
            "train_success": list(self.train_success),
            "sums": dict(self.sums),
            "counts": dict(self.counts),
            "times": dict(self.times),
            "elapsed_before": self.elapsed_before,
        }

    @classmethod
    def from_state(cls, state: dict) -> EpochProgress:
        return cls(**state)


def run_state(trainer) -> dict:
    """Everything needed to continue ``trainer``'s run exactly (tensors and plain values only)."""
    return {
        "config": OmegaConf.to_yaml(trainer.cfg, resolve=True),
        "epoch": trainer.epoch,
        "env_steps": trainer.env_steps,
        "progress": trainer.progress.state_dict(),
        "wandb_run_id": trainer.wandb_run_id,
        **trainer.agent.state_dict(),  # networks, targets, normaliser, optimisers
        "replay": trainer.replay.episodes_state(),
        "curriculum": trainer.curriculum.state_dict(),
        # before the random streams: with trainer.overlap this waits for the episodes in flight
        "collector": trainer.collector.state_dict(),
        "rng": {
            "global": rng_state(),
            "train_env": trainer.base_env.rng_state(),
            "eval_env": trainer.eval_env.rng_state(),
        },
    }


def load_run_state(trainer, state: dict) -> None:
    """Load :func:`run_state` into a trainer built from the same config; one-line error otherwise."""
    try:
        trainer.agent.load_state_dict(state)
        trainer.replay.load_episodes_state(state["replay"])
        trainer.curriculum.load_state_dict(state["curriculum"])
        trainer.epoch, trainer.env_steps = int(state["epoch"]), int(state["env_steps"])
        trainer.progress = EpochProgress.from_state(state["progress"])
        trainer.wandb_run_id = state.get("wandb_run_id")
        collector, train_env_rng = _split_worker_streams(state.get("collector", {}), state["rng"]["train_env"])
        trainer.collector.load_state_dict(collector)
        set_rng_state(state["rng"]["global"])
        trainer.base_env.set_rng_state(train_env_rng)
        trainer.eval_env.set_rng_state(state["rng"]["eval_env"])
    except (KeyError, RuntimeError, ValueError) as err:
        raise CheckpointError(
            f"checkpoint does not match this run's config ({type(err).__name__}: {str(err)[:200]})"
        ) from None


def _split_worker_streams(collector: dict, train_env_rng: dict) -> tuple[dict, dict]:
    """Checkpoints of ``trainer.overlap`` before 2026-12-22 kept the worker's noise stream in ``rng.train_env``."""
    if set(train_env_rng) == {"env", "torch"}:  # no env's own streams have this layout
        return {**collector, "worker_torch_rng": train_env_rng["torch"]}, train_env_rng["env"]
    return collector, train_env_rng

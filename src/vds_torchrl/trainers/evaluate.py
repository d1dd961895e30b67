"""``vds-eval``: a checkpoint's deterministic policy on many of the env's own uniform goals.

The per-epoch ``eval/success_rate`` uses ``trainer.n_test_rollouts`` x ``env.num_envs`` episodes
(20 by default), so it moves in steps of 0.05. A final comparison wants more episodes, and the
same goals for every run: ``vds-eval`` seeds the evaluation env itself, so two checkpoints
evaluated with the same ``--seed`` see the same goals.

    vds-eval <run dir or checkpoint> [more ...] [--episodes 200] [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from vds_torchrl.metrics_file import read_evaluations
from vds_torchrl.trainers.checkpoint import (
    CheckpointError,
    checkpoint_config,
    load_checkpoint,
    logged_epochs,
    resolve_checkpoint,
)


def load_trainer(target: str | Path, run_dir: str | Path, device: str | None = "cpu"):
    """A :class:`Trainer` rebuilt from a checkpoint's own config, with its state loaded (and no collector process).

    ``run_dir`` is a scratch folder: the trainer may write there (memory-mapped replay),
    and ``Trainer.resume_from`` is avoided on purpose, because it truncates the metric files
    of the run folder it is given.
    """
    from vds_torchrl.trainers.loop import Trainer

    path = resolve_checkpoint(target)
    state = load_checkpoint(path)
    cfg = checkpoint_config(state, path)
    cfg.logger.backends = []
    cfg.trainer.overlap = False  # nothing is collected here: no collector process (its checkpoints load either way)
    if device is not None:
        cfg.device = device
    trainer = Trainer(cfg, run_dir, callbacks=[])
    trainer.load_state_dict(state)
    return trainer


def evaluate_checkpoint(target: str | Path, episodes: int = 200, seed: int = 0, device: str = "cpu") -> dict:
    """Last-step success of the checkpoint's policy over at least ``episodes`` uniform-goal episodes."""
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    ckpt = resolve_checkpoint(target)
    with tempfile.TemporaryDirectory(prefix="vds_eval_") as scratch:
        trainer = load_trainer(ckpt, scratch, device)
        try:
            num_envs = trainer.cfg.env.num_envs
            trainer.cfg.trainer.n_test_rollouts = math.ceil(episodes / num_envs)
            trainer.eval_env.set_seed(seed)
            success, at_start = trainer.evaluate()
        finally:
            trainer.close()
    return {
        "checkpoint": str(ckpt),
        "env": trainer.cfg.env.name,
        "curriculum": trainer.cfg.curriculum.name,
        "her": bool(trainer.cfg.algo.her.enabled),
        "seed": int(trainer.cfg.seed),
        "epoch": trainer.epoch,
        "env_steps": trainer.env_steps,
        "episodes": trainer.cfg.trainer.n_test_rollouts * num_envs,
        "eval_seed": seed,
        "eval/success_rate": success,
        "eval/success_at_start": at_start,
    }


def finished_epoch(run_dir: Path) -> int | None:
    """The run's last epoch in ``metrics.jsonl`` if it reaches its resolved ``trainer.n_epochs``, else ``None``."""
    from omegaconf import OmegaConf

    cfg_path, last = run_dir / ".hydra" / "config.yaml", logged_epochs(run_dir)  # 0 without metrics
    if not cfg_path.is_file() or last == 0:
        return None
    return last if last >= int(OmegaConf.load(cfg_path).trainer.n_epochs) else None


def evaluate_finished_runs(runs: Path, out: Path, episodes: int, seed: int = 0) -> list[str]:
    """``vds-eval`` every finished run under ``runs`` that ``out`` has no entry for; returns the failures.

    An entry is keyed by its checkpoint's path relative to ``out``'s folder, its epoch, episodes and
    evaluation seed, so a clone without checkpoints keeps every entry and a run extended later is
    evaluated again at its new last epoch (the old entry stays). ``out`` is rewritten after each run:
    an interruption loses at most the evaluation in progress.

    Raises:
        ValueError: ``out`` exists but is not a list of evaluations (it is left as it is).
    """
    entries = read_evaluations(out)

    def evaluated(key: str, epoch: int) -> bool:  # >=: the episodes are rounded up to whole rounds of envs
        return any(
            (e["checkpoint"], e["epoch"], e["eval_seed"]) == (key, epoch, seed) and e["episodes"] >= episodes
            for e in entries
        )

    failed = []
    for ckpt in sorted(runs.glob("**/checkpoint.pt")):
        key = ckpt.relative_to(out.parent).as_posix()
        epoch = finished_epoch(ckpt.parent)
        if epoch is None or evaluated(key, epoch):
            continue
        print(f"vds-reproduce: evaluating {key} on {episodes} goals", flush=True)
        try:
            entry = evaluate_checkpoint(ckpt, episodes, seed)
        except (CheckpointError, ValueError) as err:
            failed.append(f"{key}: {err}")
            continue
        entries.append({**entry, "checkpoint": key})
        out.write_text(json.dumps(entries, indent=2) + "\n")
    return failed


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vds-eval", description=__doc__.split("\n\n")[0])
    p.add_argument("targets", nargs="+", type=Path, help="run folders (holding checkpoint.pt) or checkpoint files")
    p.add_argument("--episodes", type=int, default=200, help="episodes per checkpoint (default: 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation goals (default: 0)")
    p.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    p.add_argument("--json", type=Path, default=None, help="also write the results as a JSON list here")
    return p


def main(argv: list[str] | None = None) -> int:
    """Evaluate each checkpoint; exit status 1 if one cannot be loaded (the others are still reported)."""
    args = build_parser().parse_args(argv)
    results, status = [], 0
    for target in args.targets:
        try:
            r = evaluate_checkpoint(target, args.episodes, args.seed, args.device)
        except (CheckpointError, ValueError) as err:  # ValueError: bad --episodes or a ConfigError
            print(f"vds-eval: {err}", file=sys.stderr)
            status = 1
            continue
        results.append(r)
        print(
            f"{r['checkpoint']}: eval/success_rate {r['eval/success_rate']:.3f} over {r['episodes']} episodes "
            f"(met at start {r['eval/success_at_start']:.3f}) | {r['env']} {r['curriculum']} seed {r['seed']} "
            f"| epoch {r['epoch']}, env_steps {r['env_steps']}"
        )
    if args.json is not None and results:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return status


if __name__ == "__main__":
    sys.exit(main())

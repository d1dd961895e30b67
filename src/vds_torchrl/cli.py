"""``vds-train``: the Hydra entry point."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from hydra.types import RunMode
from omegaconf import DictConfig

from vds_torchrl.config import config_dir, register_configs
from vds_torchrl.run_folder import (
    RunLock,
    keep_original_hydra_files,
    restore_original_hydra_files,
    write_own_hydra_files,
)

log = logging.getLogger("vds_torchrl")

register_configs()


class RunFailed(CompactHydraException):
    """One run of a multirun failed (its one-line reason is already printed). A ``SystemExit`` would
    end the whole sweep; an exception lets Hydra run the sweep's other jobs, then exit 1 in two lines."""


def in_multirun() -> bool:
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def end_run(line: str, status: int, stop_sweep: bool = False) -> None:
    """Print ``line`` on stderr and end this run with ``status``, no traceback. In a sweep the other
    runs go on (:class:`RunFailed`) unless ``stop_sweep`` (SIGTERM / Ctrl-C stop them all)."""
    print(line, file=sys.stderr, flush=True)
    if in_multirun() and not stop_sweep:
        raise RunFailed(line) from None  # the reason is the line; no chained traceback
    sys.exit(status)


def fail(message: str, status: int = 2) -> None:
    """One line on stderr, no traceback, a non-zero exit status (in a sweep: the other runs go on)."""
    end_run(f"vds-train: error: {message}", status)


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="config")
def train(cfg: DictConfig) -> float:
    """Train one run; returns the final eval success rate (for Hydra sweepers)."""
    from vds_torchrl.errors import ConfigError
    from vds_torchrl.validation import key_for_another_curriculum, validate_config

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    if not cfg.resume:  # before torch is imported: a bad override fails in well under a second
        try:
            validate_config(cfg)
        except ConfigError as err:  # Hydra has rewritten the folder's .hydra files: a run there keeps its own
            restore_original_hydra_files(run_dir)
            fail(str(err))
        overridden = {o.split("=", 1)[0].lstrip("+~") for o in HydraConfig.get().overrides.task}
        if note := key_for_another_curriculum(cfg, overridden):
            print(f"vds-train: note: {note}", file=sys.stderr, flush=True)
    lock = RunLock(run_dir)
    try:
        return train_in_folder(cfg, run_dir, lock)
    finally:
        lock.release()  # a sweep's next job in this process may use the folder


def train_in_folder(cfg: DictConfig, run_dir: Path, lock: RunLock) -> float:
    """:func:`train` once the config is valid: pick the folder's checkpoint or start fresh, holding ``lock``."""
    from vds_torchrl.errors import ConfigError
    from vds_torchrl.trainers import Interrupted, NonFiniteError, Trainer
    from vds_torchrl.trainers.checkpoint import (
        FILENAME,
        CheckpointError,
        checkpoint_config,
        load_checkpoint,
        logged_epochs,
        resolve_checkpoint,
        saved_run_config,
        set_aside_metrics,
    )
    from vds_torchrl.viz.callbacks import run_callbacks

    checkpoint = None
    try:
        if cfg.resume and cfg.resume != "auto":  # continue the original run in its own folder
            checkpoint = resolve_checkpoint(cfg.resume)
            run_dir = lock.run_dir = checkpoint.parent
        if not lock.acquire():
            raise ConfigError(
                f"{run_dir}: another vds-train is training in this folder; wait for it, or give this run its own "
                "folder (hydra.run.dir, or in a sweep a hydra.sweep.subdir that names every swept key)"
            )
        if cfg.resume == "auto":
            checkpoint = run_dir / FILENAME if (run_dir / FILENAME).is_file() else None
            if checkpoint is not None:  # the folder's run must be this config's run, not another one's
                check_same_run(checkpoint_config(load_checkpoint(checkpoint), checkpoint), cfg, checkpoint)
            elif (logged := logged_epochs(run_dir)) >= cfg.trainer.n_epochs:
                # a committed run: its metrics travel with the repository, its checkpoint does not. Hydra has
                # just rewritten its .hydra files for this command: put the run's own back, then compare
                if (original := restore_original_hydra_files(run_dir)) is not None:
                    from omegaconf import OmegaConf

                    # read as a checkpoint's config is: an older run's keys are translated to today's first
                    check_same_run(saved_run_config(OmegaConf.load(original), original), cfg, original)
                print(
                    f"vds-train: nothing left to train: {run_dir} logged its {cfg.trainer.n_epochs} epochs "
                    f"(no {FILENAME} there to extend it)",
                    flush=True,
                )
                return float("nan")
            elif logged:
                moved = ", ".join(p.name for p in set_aside_metrics(run_dir))
                print(
                    f"vds-train: {run_dir} logged {logged} epochs but holds no {FILENAME} to resume from; "
                    f"starting it again from epoch 0 (the old metrics are kept as {moved})",
                    flush=True,
                )
        elif checkpoint is not None:
            cfg = with_resume_overrides(checkpoint_config(load_checkpoint(checkpoint), checkpoint), cfg)
        else:
            refuse_occupied(run_dir)
        if checkpoint is None:  # a fresh run: its own .hydra files (a simultaneous start's Hydra may have
            # written over them), and a copy that a later start in this folder, whose Hydra rewrites them, restores
            write_own_hydra_files(run_dir, cfg, list(HydraConfig.get().overrides.task))
            keep_original_hydra_files(run_dir)
        trainer = Trainer(cfg, run_dir, callbacks=run_callbacks(cfg))
        if checkpoint is not None:
            trainer.resume_from(checkpoint)
    except (ConfigError, CheckpointError) as err:
        if cfg.resume == "auto" or not cfg.resume:  # a refused start leaves the folder's run its own .hydra files
            restore_original_hydra_files(run_dir)  # (the folder Hydra wrote this start's files to)
        fail(str(err))
    print(
        f"vds-train: run folder {run_dir}" + (f" (resumed at epoch {trainer.epoch})" if checkpoint else ""), flush=True
    )
    try:
        history = trainer.train()
    except (Interrupted, NonFiniteError) as err:
        end_run(f"vds-train: {err}", 3, stop_sweep=isinstance(err, Interrupted))
    finally:
        trainer.close()
    if not history:
        print(
            f"vds-train: nothing left to train: the run has done {trainer.epoch} epochs, trainer.n_epochs is "
            f"{trainer.n_epochs} (resume with trainer.n_epochs=<more> to extend it); metrics in {run_dir / 'metrics.jsonl'}",
            flush=True,
        )
        return float("nan")
    final = history[-1]["eval/success_rate"]
    print(f"vds-train: done, final eval/success_rate {final:.3f}; metrics in {run_dir / 'metrics.jsonl'}", flush=True)
    return final


def refuse_occupied(run_dir: Path) -> None:
    """A fresh run does not write into a folder that holds another run's metrics or checkpoint (it would
    append to its metrics and replace its checkpoint): raise a one-line ``ConfigError`` naming the ways out."""
    from vds_torchrl.errors import ConfigError
    from vds_torchrl.trainers.checkpoint import FILENAME, logged_epochs

    metrics = run_dir / "metrics.jsonl"
    n = logged_epochs(run_dir)
    held = [f"metrics.jsonl ({n} epoch{'' if n == 1 else 's'})"] if metrics.is_file() and metrics.stat().st_size else []
    held += [FILENAME] if (run_dir / FILENAME).is_file() else []
    if not held:
        return
    where = (
        "give each job its own folder: hydra.sweep.subdir must name every swept key (e.g. add "
        "${hydra:runtime.choices.algo} for algo=a,b)"
        if in_multirun()
        else "start elsewhere with hydra.run.dir=<new folder>"
    )
    raise ConfigError(
        f"{run_dir} already holds a run ({', '.join(held)}), left as it was; continue it with resume=auto, or {where}"
    )


#: what a ``resume=<run>`` may change: the run's length and its side jobs, never what it learns
RESUMABLE_KEYS = ("trainer.n_epochs", "trainer.progress_bar", "trainer.checkpoint_every", "trainer.num_threads")
RESUMABLE_PREFIXES = ("viz", "logger", "hydra")  # their groups (logger=wandb) and keys (viz.every=5)


def with_resume_overrides(saved: DictConfig, composed: DictConfig) -> DictConfig:
    """The checkpoint's config with the command line's run-length and side-job overrides applied.

    Any other override would change the run half-way (or be silently ignored), so it fails in one
    line naming the keys that may change.
    """
    from omegaconf import OmegaConf

    for override in HydraConfig.get().overrides.task:
        key = override.split("=", 1)[0].lstrip("+~")
        if key == "resume":
            continue
        if key not in RESUMABLE_KEYS and not key.startswith(RESUMABLE_PREFIXES):
            fail(
                f"{key}: a resumed run keeps its own config; start a new run to change it "
                f"(resume=<run> accepts {', '.join(RESUMABLE_KEYS)}, viz.*, logger.*)"
            )
        if not key.startswith("hydra"):
            OmegaConf.update(saved, key, OmegaConf.select(composed, key), merge=False)
    return saved


def _flat(cfg: DictConfig) -> dict[str, object]:
    from omegaconf import OmegaConf

    out: dict[str, object] = {}

    def walk(node, prefix: str) -> None:
        for key, value in node.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(value, f"{name}.")
            else:
                out[name] = value

    try:
        container = OmegaConf.to_container(cfg, resolve=True)
    except Exception:  # an interpolation that only resolves inside a Hydra job: compare as written
        container = OmegaConf.to_container(cfg, resolve=False)
    walk(container, "")
    return out


def check_same_run(saved: DictConfig, composed: DictConfig, checkpoint: Path) -> None:
    """``resume=auto`` continues the folder's checkpoint only if it was made with this config (else ConfigError).

    Keys a resume may change (run length, side jobs, ``device``) are not compared, nor keys one of
    the two configs lacks (added to the schema since the checkpoint was written).
    """
    a, b = _flat(saved), _flat(composed)
    differ = [
        k
        for k in sorted(a.keys() & b.keys())
        if k not in (*RESUMABLE_KEYS, "resume", "device") and not k.startswith(RESUMABLE_PREFIXES) and a[k] != b[k]
    ]
    if differ:
        shown = ", ".join(f"{k} (saved {a[k]!r}, now {b[k]!r})" for k in differ[:3])
        more = f" and {len(differ) - 3} more" if len(differ) > 3 else ""
        from vds_torchrl.errors import ConfigError

        raise ConfigError(
            f"resume=auto: {checkpoint} was made with other settings: {shown}{more}; "
            "run in another folder (hydra.run.dir / hydra.sweep.dir) or resume=<run> to continue that run as it was"
        )


#: the Hydra flags a config print may carry; each takes a value (``--cfg job``), not read as an override
PRINT_FLAGS = ("--cfg", "-c", "--package", "-p")


def precheck_overrides(argv: list[str]) -> None:
    """Compose a single run's overrides once before Hydra does, so that a misspelt key, a key the
    chosen component does not have (``algo.policy_noise`` on DDPG) or an unknown choice fails in
    one line instead of Hydra's multi-line report. With ``--cfg``, which prints the config and runs
    nothing, the start-up validation runs here too. Sweeps (``-m``) and Hydra's other flags are left to Hydra."""
    flags = [a for a in argv if a.startswith("-")]
    printing = any(a in ("--cfg", "-c") or a.startswith("--cfg=") for a in flags)
    if flags and not (printing and all(a in PRINT_FLAGS or a.startswith("--cfg=") for a in flags)):
        return  # a sweep, help, another config folder: Hydra's
    values = {i + 1 for i, a in enumerate(argv) if a in PRINT_FLAGS}
    overrides = [
        a
        for i, a in enumerate(argv)
        if i not in values and not a.startswith("-") and not a.lstrip("+~").startswith("hydra")
    ]
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from vds_torchrl.config import compose_config

    try:
        cfg = compose_config(overrides)
    except (HydraException, OmegaConfBaseException) as err:
        fail(one_line(err))
    if printing and not cfg.resume:
        from vds_torchrl.errors import ConfigError
        from vds_torchrl.validation import validate_config

        try:
            validate_config(cfg)
        except ConfigError as err:
            fail(str(err))


def one_line(err: BaseException) -> str:
    """Hydra's composition error as one line with the fix."""
    lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    head = lines[0] if lines else type(err).__name__
    if head.startswith("Could not override"):
        key = head.split("'")[1] if "'" in head else "?"
        return (
            f"{key}: not a key of the composed config; check the spelling, or choose the algo/curriculum/env "
            "that has it (vds-train --cfg job prints every key)"
        )
    if "Could not find" in head:
        choice = head.split("'")[-2] if head.count("'") >= 2 else "?"
        group = choice.split("/")[0]
        options = []
        for line in lines[2:]:
            if line.startswith("Config search path"):
                break
            options.append(line)
        return f"{group}={choice.split('/', 1)[-1]}: unknown choice; choose one of {' | '.join(options)}"
    if head.startswith("Error merging override") and err.__cause__ is not None:
        override = head.removeprefix("Error merging override").strip()
        cause = (str(err.__cause__).strip().splitlines() or [type(err.__cause__).__name__])[0]
        return f"{override}: {cause}"
    return " ".join(lines)[:400]


def main() -> None:
    precheck_overrides(sys.argv[1:])
    train()


if __name__ == "__main__":
    main()

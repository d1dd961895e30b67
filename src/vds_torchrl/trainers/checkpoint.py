"""Checkpoint files: tensor-only, written atomically, loaded with ``weights_only=True``.

A checkpoint is a nested dict of tensors and plain Python scalars/strings, so
``torch.load(weights_only=True)`` can read it and a file that carries pickled code is
refused instead of executed.
"""

from __future__ import annotations

import os
import pickle
import random
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vds_torchrl.metrics_file import metric_epoch, read_metric_rows

FORMAT = "vds_torchrl/checkpoint-v1"
FILENAME = "checkpoint.pt"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used; the message names the file and the problem."""


def save_atomic(state: dict[str, Any], path: str | Path) -> Path:
    """Write ``state`` to ``path`` via a temp file + fsync + rename.

    A crash or a full disk while writing leaves the previous checkpoint untouched.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save({"format": FORMAT, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def resolve_checkpoint(target: str | Path) -> Path:
    """A run folder or a checkpoint file -> the checkpoint file."""
    target = Path(target)
    path = target / FILENAME if target.is_dir() else target
    if not path.is_file():
        raise CheckpointError(
            f"{path}: no checkpoint there; pass a run folder that holds {FILENAME} or the file itself"
        )
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint safely (tensors only) with a one-line error for bad files."""
    path = Path(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        # torch names the global a pickle asks for ("Unsupported global: GLOBAL builtins.print ...", "Trying to
        # load unsupported GLOBAL posix.system whose module posix is blocked"); anything else is a damaged file
        reason = next((line.strip() for line in str(err).splitlines() if re.search(r"\bGLOBAL\b", line, re.I)), None)
        if reason is None:
            raise CheckpointError(f"{path}: truncated or not a torch checkpoint (unpickling failed)") from None
        raise CheckpointError(
            f"{path}: refused, the file carries pickled code or objects ({reason.split('. ')[0][:160]}); "
            "only load checkpoints you trust with torch.load directly"
        ) from None
    except (EOFError, RuntimeError, zipfile.BadZipFile, ValueError, OSError, KeyError, IndexError) as err:
        # KeyError / IndexError: junk that the unpickler reads as opcodes with missing memo entries
        raise CheckpointError(
            f"{path}: truncated or not a torch checkpoint ({type(err).__name__}: {str(err)[:160]})"
        ) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a vds_torchrl checkpoint (expected format {FORMAT!r})")
    return state


def checkpoint_config(state: dict[str, Any], path: str | Path):
    """The run config saved in a checkpoint, laid over today's schema (see :func:`saved_run_config`)."""
    if "config" not in state:
        raise CheckpointError(f"{path}: the checkpoint holds no run config; it cannot be resumed or evaluated")
    return saved_run_config(state["config"], path)


def saved_run_config(config: Any, path: str | Path):
    """A run's saved config (a checkpoint's, or a run folder's ``.hydra/original/config.yaml``) over today's schema.

    Keys added to the schema since the run was made get their defaults, and the keys that earlier
    versions spelt differently are translated (:func:`upgrade_config`), so a run from an older
    version still resumes, evaluates and is recognised by ``resume=auto``; any other key the
    schema does not know is refused in one line.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from vds_torchrl.algorithms import ALGORITHMS
    from vds_torchrl.config import Config

    try:
        saved = upgrade_config(OmegaConf.to_container(OmegaConf.create(config)))
        schema = OmegaConf.structured(Config)
        # the saved algorithm's own schema (TD3/SAC add fields to the base AlgoConfig)
        algo_name = (saved.get("algo") or {}).get("name", "ddpg")
        if algo_name in ALGORITHMS:
            schema.algo = OmegaConf.structured(ALGORITHMS[algo_name].schema)
        return OmegaConf.merge(schema, OmegaConf.create(saved))
    except (OmegaConfBaseException, KeyError) as err:
        first = str(err).splitlines()[0][:160] if str(err) else type(err).__name__
        raise CheckpointError(
            f"{path}: its config does not fit this version of vds_torchrl ({first}); "
            "evaluate or resume it with the version that wrote it"
        ) from None


def upgrade_config(saved: dict[str, Any]) -> dict[str, Any]:
    """Translate a config written before the registry refactor (checkpoint-v1, Dec 2026) to today's keys.

    ``logger.backend`` became the list ``logger.backends``; ``trainer.n_epochs``/``n_cycles`` null
    meant the env's; ``algo.her.relabel_probability`` overrode ``replay_k``; curricula gained
    ``method`` (the registry key) beside their label ``name``; ``env.max_episode_steps`` null
    meant the task's own T.
    """
    logger, trainer = saved.get("logger", {}), saved.get("trainer", {})
    env, her = saved.get("env", {}), saved.get("algo", {}).get("her", {})
    if "backend" in logger:
        backend = logger.pop("backend")
        logger["backends"] = {"csv": ["csv"], "wandb": ["csv", "wandb"]}.get(backend, [])
    for key in ("n_epochs", "n_cycles"):
        if key in trainer and trainer[key] is None:
            trainer[key] = env.get(key)
    if "relabel_probability" in her:
        p = her.pop("relabel_probability")
        if p is not None:
            her["replay_k"] = float("inf") if p >= 1 else p / (1 - p)
    curriculum = saved.get("curriculum", {})
    if curriculum and "method" not in curriculum:
        curriculum["method"] = curriculum.get("name")
    if "max_episode_steps" in env and env["max_episode_steps"] is None:
        from vds_torchrl.envs.registry import spec_for_id

        env["max_episode_steps"] = spec_for_id(env["id"]).max_episode_steps
    return saved


# ---------------------------------------------------------------------- RNG state as tensors
def rng_state() -> dict[str, Any]:
    """torch (CPU and, once initialised, CUDA), numpy and python global RNG states, as tensors and ints only."""
    np_name, np_keys, np_pos, np_has_gauss, np_gauss = np.random.get_state()
    py_version, py_internal, py_gauss = random.getstate()
    # on CUDA, exploration noise, replay draws and VDS's multinomial come from the device generators
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_available() and torch.cuda.is_initialized() else []
    return {
        "torch": torch.get_rng_state(),
        "cuda": cuda,
        "numpy": {
            "keys": torch.from_numpy(np_keys.astype(np.int64)),
            "pos": int(np_pos),
            "has_gauss": int(np_has_gauss),
            "gauss": float(np_gauss),
            "name": np_name,
        },
        "python": {
            "version": int(py_version),
            "internal": torch.tensor(py_internal, dtype=torch.int64),
            "gauss": py_gauss if py_gauss is None else float(py_gauss),
        },
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    cuda = state.get("cuda", [])  # absent in checkpoints written before it was saved
    if cuda and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(cuda)
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    p = state["python"]
    random.setstate((p["version"], tuple(int(x) for x in p["internal"].tolist()), p["gauss"]))


def logged_epochs(run_dir: str | Path) -> int:
    """The last epoch in ``run_dir/metrics.jsonl`` (0 without one): what a run folder shows it has done.

    Lines that do not parse (a run killed mid-write) or carry no numeric epoch are skipped.
    """
    epochs = [e for row in read_metric_rows(Path(run_dir) / "metrics.jsonl") if (e := metric_epoch(row)) is not None]
    return max(epochs, default=0)


#: what a run started again in its folder sets aside (metric files and figures; its .hydra files it replaces)
SET_ASIDE = ("metrics.jsonl", "csv", "figures")


def set_aside_metrics(run_dir: str | Path) -> list[Path]:
    """Rename a run folder's metric files and figures to ``<name>.stale[-k]`` (the first free ``k``), so that a
    run started again in the folder neither appends to them nor overwrites them."""
    run_dir, moved = Path(run_dir), []
    for name in SET_ASIDE:
        source = run_dir / name
        if not source.exists():
            continue
        stem, suffix = Path(name).stem, Path(name).suffix  # metrics.jsonl -> metrics.stale[-k].jsonl
        k, target = 1, run_dir / f"{stem}.stale{suffix}"
        while target.exists():
            k += 1
            target = run_dir / f"{stem}.stale-{k}{suffix}"
        source.replace(target)
        moved.append(target)
    return moved

"""A run folder's own records and who may write into it (no torch import: the CLI uses this before torch loads).

Hydra rewrites ``<run>/.hydra/*.yaml`` at every start in a folder, before any of our code runs, so a
refused start would leave a finished run described by the refused command. Each run keeps a copy of
its own in ``.hydra/original/`` and puts it back when a start is refused. :class:`RunLock` stops two
processes from training in one folder at once (two jobs of a parallel sweep whose subdir does not tell
them apart both find the folder empty).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: runs go unlocked
    fcntl = None

ORIGINAL_HYDRA = ".hydra/original"  # a copy of the run's own .hydra/*.yaml: Hydra rewrites them at every start


def keep_original_hydra_files(run_dir: str | Path) -> None:
    """Copy the run's ``.hydra/*.yaml`` (written by Hydra for this start) to ``.hydra/original/``."""
    hydra_dir, original = Path(run_dir) / ".hydra", Path(run_dir) / ORIGINAL_HYDRA
    if hydra_dir.is_dir():
        original.mkdir(parents=True, exist_ok=True)
        for path in hydra_dir.glob("*.yaml"):
            shutil.copy2(path, original / path.name)


def restore_original_hydra_files(run_dir: str | Path) -> Path | None:
    """Put the run's own ``.hydra/*.yaml`` back over the ones Hydra wrote for this start; returns the original
    ``config.yaml`` (None for folders made before originals were kept)."""
    hydra_dir, original = Path(run_dir) / ".hydra", Path(run_dir) / ORIGINAL_HYDRA
    if not (original / "config.yaml").is_file():
        return None
    for path in original.glob("*.yaml"):
        shutil.copy2(path, hydra_dir / path.name)
    return original / "config.yaml"


def write_own_hydra_files(run_dir: str | Path, cfg, overrides: list[str]) -> None:
    """Write this run's ``config.yaml`` and ``overrides.yaml`` as Hydra does (unresolved), over whatever a
    simultaneous start's Hydra wrote there; ``hydra.yaml`` is left as it is."""
    from omegaconf import OmegaConf

    hydra_dir = Path(run_dir) / ".hydra"
    hydra_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, hydra_dir / "config.yaml", resolve=False)
    OmegaConf.save(OmegaConf.create(list(overrides)), hydra_dir / "overrides.yaml")


class RunLock:
    """An exclusive, non-blocking ``flock`` on the run folder itself, held while a run trains in it.

    ``acquire()`` returns False when another process holds it; the lock goes with the process (also when
    it is killed), so a crashed run never leaves a stale lock behind. Where the file system has no ``flock``
    (some network mounts) or the platform no ``fcntl``, the run goes on unlocked rather than being refused.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir, self._fd = Path(run_dir), None

    def acquire(self) -> bool:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if fcntl is None:
            return True
        fd = os.open(self.run_dir, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # held by another process
            os.close(fd)
            return False
        except OSError:  # no flock on this file system (ENOLCK, EINVAL, ...): unlocked, not refused
            os.close(fd)
            return True
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

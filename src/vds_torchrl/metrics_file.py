"""Reading a run's ``metrics.jsonl`` (one JSON object per epoch), tolerant of what a killed run leaves.

Every reader of the file goes through here: the epoch count of ``resume=auto``, the resume cut,
``vds-plot``'s curves and ``vds-reproduce``'s compute sum. Only ``json`` and ``pathlib``: ``vds-plot``
runs where torch is not installed.
"""

from __future__ import annotations

import json
from pathlib import Path


def parse_metric_line(line: str) -> dict | None:
    """One row, or ``None`` for a line that is blank, cut short (a run killed mid-write) or not a JSON object."""
    try:
        row = json.loads(line)
    except ValueError:
        return None
    return row if isinstance(row, dict) else None


def metric_epoch(row: dict | None) -> int | None:
    """The row's epoch, ``None`` when it has no numeric one (such a row counts for no epoch)."""
    epoch = None if row is None else row.get("epoch")
    if isinstance(epoch, int | float) and not isinstance(epoch, bool):
        return int(epoch)
    return None


def read_metric_rows(path: str | Path) -> list[dict]:
    """The rows of a ``metrics.jsonl`` that parse (see :func:`parse_metric_line`); ``[]`` without the file."""
    path = Path(path)
    if not path.is_file():
        return []
    return [row for line in path.read_text().splitlines() if (row := parse_metric_line(line)) is not None]


def read_evaluations(path: str | Path) -> list[dict]:
    """The entries of a ``final_eval.json`` (a JSON list of ``vds-eval`` results); ``[]`` without the file.

    Raises:
        ValueError: the file is not such a list (one line naming the fix; the file is left as it is).
    """
    path = Path(path)
    if not path.is_file():
        return []
    try:
        entries = json.loads(path.read_text())
    except ValueError as err:
        entries = err
    if not isinstance(entries, list) or not all(isinstance(e, dict) and "checkpoint" in e for e in entries):
        raise ValueError(f"{path}: not a JSON list of vds-eval results; fix it or move it aside")
    return entries

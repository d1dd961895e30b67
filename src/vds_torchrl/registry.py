"""A registry per component kind (envs, algorithms, curricula): name -> entry.

The registries are the one list of what exists: the Hydra schemas are stored from them
(:func:`vds_torchrl.config.register_configs`), the builders look entries up in them, ``vds-plot``
orders tasks by them and the tests parametrise over them.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import Generic, TypeVar

from vds_torchrl.errors import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """Named entries of one component kind, in registration order.

    ``key`` is the config key that selects an entry (``env``, ``algo.name``, ...); an unknown
    name raises :class:`ConfigError` naming it and the known choices.
    """

    def __init__(self, kind: str, key: str) -> None:
        self.kind, self.key = kind, key
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> T:
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._entries[name] = entry
        return entry

    def __getitem__(self, name: str) -> T:
        try:
            return self._entries[name]
        except KeyError:
            raise ConfigError(
                f"{self.key}={name}: unknown {self.kind}; choose one of {', '.join(self._entries)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> list[str]:
        return list(self._entries)

    def items(self) -> list[tuple[str, T]]:
        return list(self._entries.items())


def load_object(path: str):
    """``"package.module:attr"`` -> the object; entries name their code this way so that reading a
    registry (composing a config, ``vds-train --help``) does not import torch."""
    module, _, attr = path.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj

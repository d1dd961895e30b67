"""Goal curricula (``curriculum=`` config group) and their registry.

An entry names the curriculum's config schema and a builder
``build(cfg, env=, agent=, replay=, gamma=, device=, keys=) -> Curriculum``.
Adding a curriculum = one module here, one yaml under ``conf/curriculum/``, one line below;
a preset of an existing one (``vds_light``) is a yaml only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vds_torchrl.config import CurriculumConfig
from vds_torchrl.curriculum.base import Curriculum, UniformCurriculum, make_uniform_curriculum
from vds_torchrl.curriculum.vds import make_vds_curriculum
from vds_torchrl.registry import Registry


@dataclass(frozen=True)
class CurriculumSpec:
    schema: type  # structured config of ``curriculum.*``
    build: Callable[..., Curriculum]


CURRICULA: Registry[CurriculumSpec] = Registry("curriculum", "curriculum.method")
CURRICULA.register("uniform", CurriculumSpec(schema=CurriculumConfig, build=make_uniform_curriculum))
CURRICULA.register("vds", CurriculumSpec(schema=CurriculumConfig, build=make_vds_curriculum))

__all__ = ["CURRICULA", "Curriculum", "CurriculumSpec", "UniformCurriculum"]

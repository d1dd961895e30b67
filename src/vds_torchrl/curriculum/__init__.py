"""Goal curricula (``curriculum=`` config group) and their registry.

An entry names the curriculum's config schema and its builder (as ``"module:function"``, loaded
when a run is built): ``build(cfg, env=, agent=, replay=, gamma=, device=, keys=) -> Curriculum``.
Adding a curriculum = one module here, one yaml under ``conf/curriculum/``, one line below;
a preset of an existing one (``vds_light``) is a yaml only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vds_torchrl.config import CurriculumConfig
from vds_torchrl.curriculum.base import Curriculum, UniformCurriculum
from vds_torchrl.registry import Registry, load_object


@dataclass(frozen=True)
class CurriculumSpec:
    schema: type  # structured config of ``curriculum.*``
    build: str  # "module:function" of the builder

    def builder(self) -> Callable[..., Curriculum]:
        return load_object(self.build)


CURRICULA: Registry[CurriculumSpec] = Registry("curriculum", "curriculum.method")
CURRICULA.register("uniform", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.base:make_uniform_curriculum"))
CURRICULA.register("vds", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.vds:make_vds_curriculum"))
for _name in ("alp_gmm", "covar_gmm", "riac", "goal_gan", "mega", "omega"):  # builder: make_<name>_curriculum
    CURRICULA.register(
        _name, CurriculumSpec(CurriculumConfig, f"vds_torchrl.curriculum.{_name}:make_{_name}_curriculum")
    )

__all__ = ["CURRICULA", "Curriculum", "CurriculumSpec", "UniformCurriculum"]

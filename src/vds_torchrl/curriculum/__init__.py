"""Goal curricula (``curriculum=`` config group) and their registry.

An entry names the curriculum's config schema and its builder (as ``"module:function"``, loaded
when a run is built): ``build(cfg, env=, agent=, replay=, gamma=, device=, keys=, autocast=) -> Curriculum``.
Every curriculum shares one flat schema (``CurriculumConfig``: each key is commented with the
methods that read it), so ``debug=smoke`` and sweeps can set keys whatever the method.
Adding a curriculum = one module here, one yaml under ``conf/curriculum/``, one line below (and its
name in the ``experiment=paper_baselines`` sweep, which a test holds to every registered curriculum);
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
CURRICULA.register(
    "alp_gmm", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.alp_gmm:make_alp_gmm_curriculum")
)
CURRICULA.register(
    "covar_gmm", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.covar_gmm:make_covar_gmm_curriculum")
)
CURRICULA.register("riac", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.riac:make_riac_curriculum"))
CURRICULA.register(
    "goal_gan", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.goal_gan:make_goal_gan_curriculum")
)
CURRICULA.register("mega", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.mega:make_mega_curriculum"))
CURRICULA.register("omega", CurriculumSpec(CurriculumConfig, "vds_torchrl.curriculum.mega:make_omega_curriculum"))

__all__ = ["CURRICULA", "Curriculum", "CurriculumSpec", "UniformCurriculum"]

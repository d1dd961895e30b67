"""Goal curricula (``curriculum=`` config group)."""

from vds_torchrl.curriculum.base import Curriculum, UniformCurriculum

__all__ = ["Curriculum", "UniformCurriculum"]

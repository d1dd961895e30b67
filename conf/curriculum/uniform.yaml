# HER baseline: every training goal comes from the env's own uniform goal distribution
defaults:
  - /schema/curriculum/uniform@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: uniform  # label in run names, wandb groups and plots
method: uniform  # registry entry (src/vds_torchrl/curriculum/__init__.py)

# RIAC (Baranes & Oudeyer 2009): goal-box regions split by learning progress, sampled in proportion to it (SPEC section 7)
defaults:
  - /schema/curriculum/riac@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: riac  # label in run names, wandb groups and plots
method: riac  # registry entry (src/vds_torchrl/curriculum/__init__.py)
random_ratio: 0.2  # share of uniform goals from the goal box
region_max_points: 200  # (goal, return) pairs that make a region split
region_split_attempts: 50  # random splits tried; the one with the largest ALP difference is kept
region_min_fraction: 0.1667  # smallest child side / initial side per dimension (1/6)

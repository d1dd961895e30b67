# Goal-space figures during training (docs/heatmaps.md)
defaults:
  - /schema/viz/base@_here_  # the typed schema: VizConfig in src/vds_torchrl/config.py
  - _self_

every: 0  # epochs between goal-space figures (PNG in <run>/figures, and wandb); 0: off
grid: 41  # grid points per axis of the goal-space heat-maps

# vds_torchrl/MazeC-v0: T = 50
defaults:
  - env_schema
  - _self_

name: maze_c
id: vds_torchrl/MazeC-v0
max_episode_steps: 50
n_cycles: 10  # cycles per epoch
n_epochs: 50  # default training length

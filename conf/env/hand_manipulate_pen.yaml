# HandManipulatePen-v1: T = 100
defaults:
  - env_schema
  - _self_

name: hand_manipulate_pen
id: HandManipulatePen-v1
max_episode_steps: 100
n_cycles: 50  # cycles per epoch
n_epochs: 50  # default training length

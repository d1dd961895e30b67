# HandReach-v3: T = 50
defaults:
  - env_schema
  - _self_

name: hand_reach
id: HandReach-v3
max_episode_steps: 50
n_cycles: 50  # cycles per epoch
n_epochs: 50  # default training length

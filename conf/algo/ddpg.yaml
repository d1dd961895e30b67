# Plain DDPG: ddpg_her without hindsight relabelling
defaults:
  - ddpg_her
  - _self_

her:
  enabled: false

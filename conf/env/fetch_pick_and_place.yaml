# FetchPickAndPlace-v4: T = 50
defaults:
  - env_schema
  - _self_

name: fetch_pick_and_place
id: FetchPickAndPlace-v4
max_episode_steps: 50
n_cycles: 50  # cycles per epoch
n_epochs: 50  # default training length

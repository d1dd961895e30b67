# FetchReach-v4: T = 50
defaults:
  - env_schema
  - _self_

name: fetch_reach
id: FetchReach-v4
max_episode_steps: 50
n_cycles: 10  # cycles per epoch
n_epochs: 5  # default training length

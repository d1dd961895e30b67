# Plain DDPG: ddpg_her without hindsight relabelling
defaults:
  - ddpg_her  # everything else as DDPG + HER
  - _self_

her:
  enabled: false  # no relabelling: every replayed goal is the episode's own

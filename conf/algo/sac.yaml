# Plain SAC: sac_her without hindsight relabelling
defaults:
  - sac_her  # everything else as SAC + HER
  - _self_

her:
  enabled: false  # no relabelling: every replayed goal is the episode's own

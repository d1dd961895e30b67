# Plain TD3: td3_her without hindsight relabelling
defaults:
  - td3_her  # everything else as TD3 + HER
  - _self_

her:
  enabled: false  # no relabelling: every replayed goal is the episode's own

# env=ant_umaze: its id, T and schedule are the env registry's (src/vds_torchrl/envs/registry.py)
defaults:
  - /schema/env/ant_umaze@_here_  # name, id, max_episode_steps, n_cycles, n_epochs from the registry
  - _self_
# override per task here, e.g. max_episode_steps: 100

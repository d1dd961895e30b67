# VDS with the lighter ensemble schedule (256 x 40 per cycle, like the DDPG updates); same proposal.
# The default of the authors' released runner (vds_config.py); the paper's text states 1000 x 100 (curriculum=vds).
defaults:
  - vds  # everything else as the paper preset
  - _self_

name: vds_light  # label in run names, wandb groups and plots
ensemble_batch_size: 256  # transitions per member per update (original goals, no HER)
ensemble_n_batches: 40  # ensemble updates per cycle

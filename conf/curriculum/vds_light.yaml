# VDS with the lighter ensemble schedule (256 x 40 per cycle, like the DDPG updates); same proposal.
# The default of the authors' released runner (vds_config.py); the paper's text states 1000 x 100 (curriculum=vds).
defaults:
  - curriculum_schema
  - _self_

name: vds
ensemble_size: 3  # K value functions, each with its own normaliser and target net
n_candidates: 1000  # N goals from the env's own distribution scored per reset
disagreement: identity  # f(std): identity | var | exp | tanh | square | uniform
ensemble_batch_size: 256  # transitions per member per update (original goals, no HER)
ensemble_n_batches: 40  # ensemble updates per cycle
ensemble_lr: 1.0e-3  # Adam learning rate of each member

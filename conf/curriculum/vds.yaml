# Value Disagreement Sampling with the paper's settings (SPEC section 3, Appendix D of the paper)
defaults:
  - /schema/curriculum/vds@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: vds  # label in run names, wandb groups and plots
method: vds  # registry entry (src/vds_torchrl/curriculum/__init__.py)
ensemble_size: 3  # K value functions, each with its own normaliser and target net
n_candidates: 1000  # N goals from the env's own distribution scored per reset
disagreement: identity  # f(std): identity | var | exp | tanh | square | uniform
ensemble_batch_size: 1000  # transitions per member per update (original goals, no HER)
ensemble_n_batches: 100  # ensemble updates per cycle
ensemble_lr: 1.0e-3  # Adam learning rate of each member

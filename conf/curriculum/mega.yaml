# MEGA (Pitis et al. 2020, mrl): the least-density achieved goal among replayed candidates above a Q cutoff (SPEC section 7)
defaults:
  - /schema/curriculum/mega@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: mega  # label in run names, wandb groups and plots
method: mega  # registry entry (src/vds_torchrl/curriculum/__init__.py)
n_candidates: 500  # achieved goals drawn from the replay buffer per reset
kde_bandwidth: 0.1  # Gaussian KDE bandwidth on standardised achieved goals
kde_refit_every: 10  # cycles between KDE refits
kde_samples: 10000  # achieved goals a KDE fit uses at most
cutoff_init: -3.0  # initial cutoff on Q(s0, pi(s0, g), g), also its cap (mrl)
cutoff_step: 1.0  # cutoff change when the chosen goals' recent success leaves the band
cutoff_success_low: 0.3  # recent success at or below: raise the cutoff (easier goals, mrl)
cutoff_success_high: 0.7  # recent success at or above: lower the cutoff (harder goals, mrl)

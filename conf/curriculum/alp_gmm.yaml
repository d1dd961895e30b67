# ALP-GMM (Portelas et al. 2019): GMMs over (goal, absolute learning progress), defaults of the authors' TeachMyAgent code (SPEC section 7)
defaults:
  - /schema/curriculum/alp_gmm@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: alp_gmm  # label in run names, wandb groups and plots
method: alp_gmm  # registry entry (src/vds_torchrl/curriculum/__init__.py)
random_ratio: 0.2  # share of uniform goals from the goal box
bootstrap_episodes: 250  # first episodes with uniform goals
fit_every: 250  # episodes between GMM fits
fit_window: 250  # most recent (goal, ALP) points a fit uses
gmm_min_components: 2  # fewest Gaussians tried (best by AIC)
gmm_max_components: 10  # most Gaussians tried

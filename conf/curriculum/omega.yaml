# OMEGA (Pitis et al. 2020, mrl): MEGA, but the env's own goal with probability alpha, alpha rising as achieved goals cover the desired ones
defaults:
  - mega  # MEGA's settings (and the typed schema)
  - _self_

name: omega  # label in run names, wandb groups and plots
method: omega  # registry entry (src/vds_torchrl/curriculum/__init__.py)
omega_bias: -3.0  # b in alpha = 1 / max(b + KL(p_dg || p_ag), 1)
omega_dg_samples: 1000  # desired goals kept for the KL estimate

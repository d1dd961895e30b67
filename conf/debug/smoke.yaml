# @package _global_
# Shrinks any run to seconds: 1 epoch of 2 cycles, a few updates, 2 test rollouts
trainer:
  n_epochs: 1  # one epoch
  n_cycles: 2  # of two cycles
  n_test_rollouts: 1  # one evaluation rollout per parallel env
  progress_bar: false  # plain epoch lines, no tqdm
algo:
  n_batches: 2  # DDPG updates per cycle
  batch_size: 32  # minibatch of a DDPG update
  buffer_size: 10000  # replay capacity in transitions (small: quick to allocate)
curriculum:
  n_candidates: 16  # VDS candidate goals per proposal
  ensemble_batch_size: 32  # VDS minibatch per member per update
  ensemble_n_batches: 2  # VDS ensemble updates per cycle
  fit_every: 4  # episodes between GMM fits (alp_gmm, covar_gmm)
  bootstrap_episodes: 2  # uniform episodes before the first fit (alp_gmm, covar_gmm)
  fit_window: 16  # points per GMM fit (alp_gmm, covar_gmm)
  gmm_max_components: 3  # Gaussians tried per fit (alp_gmm, covar_gmm)
  region_max_points: 8  # pairs that split a region (riac)
  gan_update_size: 4  # labelled goals between GAN trainings (goal_gan)
  gan_iterations: 2  # GAN steps per training (goal_gan)
  gan_hidden: 16  # GAN hidden units (goal_gan)
  kde_refit_every: 1  # cycles between KDE refits (mega, omega)
  kde_samples: 200  # achieved goals per KDE fit (mega, omega)
  omega_dg_samples: 16  # desired goals of the KL estimate (omega)

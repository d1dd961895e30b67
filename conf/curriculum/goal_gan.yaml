# GoalGAN (Florensa et al. 2018): an LSGAN generating goals of intermediate difficulty (SPEC section 7)
defaults:
  - /schema/curriculum/goal_gan@_here_  # the typed schema: CurriculumConfig in src/vds_torchrl/config.py
  - _self_

name: goal_gan  # label in run names, wandb groups and plots
method: goal_gan  # registry entry (src/vds_torchrl/curriculum/__init__.py)
goid_low: 0.1  # a goal is of intermediate difficulty when its mean success is >= goid_low
goid_high: 0.9  # ... and <= goid_high (TeachMyAgent: 0.25, 0.75)
gan_rollouts_per_goal: 2  # episodes per generated goal before it is labelled
gan_p_old: 0.2  # share of goals replayed from earlier intermediate-difficulty goals
gan_goal_noise: 0.05  # Gaussian noise std on generated goals, in goal-box units
gan_update_size: 100  # labelled goals between GAN trainings
gan_iterations: 200  # generator and discriminator steps per GAN training
gan_noise_dim: 4  # generator input noise size
gan_hidden: 256  # hidden units of the generator and the discriminator
gan_lr: 1.0e-3  # Adam learning rate of both networks

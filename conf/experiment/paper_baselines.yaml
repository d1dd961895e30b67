# @package _global_
# Paper Section 5.2 on the mazes: 3 mazes x {VDS+HER, HER, ALP-GMM, Covar-GMM, RIAC, GoalGAN, MEGA, OMEGA} x 3 seeds
#   vds-train -m experiment=paper_baselines [hydra/launcher=parallel|slurm] [logger=wandb]
#   vds-plot multirun/paper_baselines/<date_time>
# A single run (no -m) is VDS+HER on maze A, seed 0. Every curriculum learns on the same DDPG+HER agent
# (the paper ran its GMM baselines on SAC; the backbone issue adds algo=sac_her for that comparison).
defaults:
  - override /env: maze_a
  - override /algo: ddpg_her  # Baselines HER hyper-parameters (SPEC section 3)
  - override /curriculum: vds

# Each curriculum runs with its group's published defaults (SPEC section 7), not restated here, so that
# debug=smoke still shrinks a run.

logger:
  group: paper_baselines-${env.name}-${curriculum.name}  # one wandb group per curve
  tags: [paper_baselines]

hydra:
  sweep:
    dir: multirun/paper_baselines/${now:%Y-%m-%d_%H-%M-%S}  # one folder per sweep
  sweeper:
    params:
      env: maze_a,maze_b,maze_c
      curriculum: vds,uniform,alp_gmm,covar_gmm,riac,goal_gan,mega,omega  # VDS, HER and the six other curricula
      seed: range(0,3)  # 3 seeds (issue 17 asks for 5 of vds and uniform)

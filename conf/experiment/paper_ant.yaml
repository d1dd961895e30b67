# @package _global_
# Paper Figure 5: 2 Ant tasks x {VDS+HER, HER, GoalGAN} x 5 seeds = 30 runs (docs/results/ant)
#   vds-train -m experiment=paper_ant [hydra/launcher=parallel|slurm] [logger=wandb]
#   vds-plot multirun/paper_ant/<date_time>
# A single run (no -m) is VDS+HER on the U-maze, seed 0. Episodes last T = 500 steps from a fixed start
# (envs/ant_maze.py); 30 epochs of 10 cycles x 2 envs x 500 steps = 300k env steps.
defaults:
  - override /env: ant_umaze
  - override /algo: ddpg_her  # Baselines HER hyper-parameters (SPEC section 3)
  - override /curriculum: vds

# Baselines' update schedule per unit of experience: 40 updates and one target update per 100 env steps on
# Fetch (2 envs x T = 50). A cycle here is 2 x 500 = 1000 steps, so 400 updates per cycle, target every 40.
algo:
  n_batches: 400  # DDPG updates per cycle: Baselines' 0.4 per env step
  target_update_every: 40  # one polyak target update per 40 updates, as Baselines' once per 40-update cycle

logger:
  group: paper_ant-${env.name}-${curriculum.name}  # one wandb group per panel line
  tags: [paper_ant]

hydra:
  sweep:
    dir: multirun/paper_ant/${now:%Y-%m-%d_%H-%M-%S}  # one folder per sweep
  sweeper:
    params:
      env: ant_umaze,ant_open
      curriculum: vds,uniform,goal_gan  # VDS+HER, HER and GoalGAN (paper Figure 5)
      seed: range(0,5)  # 5 seeds, as in the paper

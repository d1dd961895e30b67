# @package _global_
# Paper Figure 3, Hand panels: 9 Hand tasks x {VDS+HER, HER} x 5 seeds = 90 runs (docs/reproducing.md)
#   vds-train -m experiment=paper_hand [hydra/launcher=parallel|slurm] [logger=wandb]
#   vds-plot multirun/paper_hand/<date_time>
# A single run (no -m) is VDS+HER on HandManipulateBlockRotateXYZ, seed 0.
defaults:
  - override /env: hand_manipulate_block_rotate_xyz
  - override /algo: ddpg_her  # Baselines HER hyper-parameters (SPEC section 3)
  - override /curriculum: vds

# The paper's settings are the groups' own defaults, not restated here (so that debug=smoke still shrinks
# a run): ddpg_her = Baselines HER (3 x 256, batch 256, 40 updates/cycle, polyak 0.95, replay_k 4);
# vds = K 3, N 1000 candidates, f identity, 100 ensemble updates of batch 1000 per cycle; 2 parallel envs,
# 10 test rollouts per env, env.n_epochs epochs of env.n_cycles cycles.

logger:
  group: paper_hand-${env.name}-${curriculum.name}  # one wandb group per panel line
  tags: [paper_hand]

hydra:
  sweep:
    dir: multirun/paper_hand/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env: hand_reach,hand_manipulate_block,hand_manipulate_block_rotate_parallel,hand_manipulate_block_rotate_xyz,hand_manipulate_block_rotate_z,hand_manipulate_egg,hand_manipulate_egg_rotate,hand_manipulate_pen,hand_manipulate_pen_rotate
      curriculum: vds,uniform  # VDS+HER and the HER baseline
      seed: range(0,5)  # 5 seeds, as in the paper

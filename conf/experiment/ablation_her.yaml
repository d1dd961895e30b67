# @package _global_
# VDS with and without HER (paper Appendix G): vds-train -m experiment=ablation_her
defaults:
  - override /env: fetch_push

logger:
  tags: [ablation_her]
  group: ${env.name}-${curriculum.name}-her_${algo.her.enabled}  # DDPG, HER, VDS, VDS+HER

hydra:
  sweeper:
    params:
      algo: ddpg,ddpg_her  # plain DDPG / DDPG + HER
      curriculum: uniform,vds  # uniform goals / VDS goals
      seed: range(0,5)  # 5 seeds, as in the paper
  sweep:
    dir: multirun/ablation_her/${now:%Y-%m-%d_%H-%M-%S}  # one folder per sweep
    subdir: ${env.name}/${curriculum.name}_her=${algo.her.enabled}/seed=${seed}  # one folder per combination and seed

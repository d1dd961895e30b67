# @package _global_
# Ablation of the disagreement function f (paper Appendix E): vds-train -m experiment=ablation_f
defaults:
  - override /env: fetch_push
  - override /curriculum: vds

logger:
  tags: [ablation_f]
  group: ${env.name}-vds-f_${curriculum.disagreement}  # one wandb group per f

hydra:
  sweeper:
    params:
      curriculum.disagreement: identity,exp,tanh,square  # the paper's f choices
      seed: range(0,5)  # 5 seeds, as in the paper
  sweep:
    dir: multirun/ablation_f/${now:%Y-%m-%d_%H-%M-%S}  # one folder per sweep
    subdir: ${env.name}/vds_f=${curriculum.disagreement}/seed=${seed}  # one folder per f and seed

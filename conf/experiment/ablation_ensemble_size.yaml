# @package _global_
# Ablation of the ensemble size K (paper Appendix F): vds-train -m experiment=ablation_ensemble_size
defaults:
  - override /env: fetch_push
  - override /curriculum: vds

logger:
  tags: [ablation_ensemble_size]
  group: ${env.name}-vds-K${curriculum.ensemble_size}  # one wandb group per K

hydra:
  sweeper:
    params:
      curriculum.ensemble_size: 2,3,5,10  # K = 1 cannot disagree; the paper compares 3 with 10
      seed: range(0,5)  # 5 seeds, as in the paper
  sweep:
    dir: multirun/ablation_ensemble_size/${now:%Y-%m-%d_%H-%M-%S}  # one folder per sweep
    subdir: ${env.name}/vds_K=${curriculum.ensemble_size}/seed=${seed}  # one folder per K and seed

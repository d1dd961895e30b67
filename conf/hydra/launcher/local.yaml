# @package _global_
defaults:
  - joblib@hydra.launcher
  - _self_
hydra:
  launcher:
    n_jobs: 2
  job:
    env_set:
      OMP_NUM_THREADS: "1"
      MKL_NUM_THREADS: "1"

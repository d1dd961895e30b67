# @package _global_
# Parallel local runs: hydra-joblib-launcher (`hydra/launcher=joblib`) with one thread per job.
#   vds-train -m env=maze_a,maze_b seed=0,1,2 hydra/launcher=parallel hydra.launcher.n_jobs=4
# Each job is a loky worker process; its torch/OpenMP/BLAS thread pools are sized from the
# variables below when torch is first imported in that worker, so N jobs use N threads in total
# instead of N x cores. More threads per job: trainer.num_threads=2 (torch.set_num_threads in the job), or
# hydra.job.env_set.OMP_NUM_THREADS="'2'" (quoted: Hydra passes env_set values to os.environ, which takes strings only).
# Package _global_ because the thread variables live in hydra.job, not in hydra.launcher.
defaults:
  - joblib@hydra.launcher
  - _self_

hydra:
  launcher:
    n_jobs: -1  # concurrent runs; -1: one per CPU core
    verbose: 0  # >0: joblib prints progress
  job:
    env_set:
      OMP_NUM_THREADS: "1"  # torch intra-op threads of each job
      MKL_NUM_THREADS: "1"
      OPENBLAS_NUM_THREADS: "1"

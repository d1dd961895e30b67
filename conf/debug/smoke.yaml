# @package _global_
# Shrinks any run to seconds: 1 epoch of 2 cycles, a few updates, 2 test rollouts
trainer:
  n_epochs: 1
  n_cycles: 2
  n_test_rollouts: 1
  progress_bar: false
algo:
  n_batches: 2
  batch_size: 32
  buffer_size: 10000
curriculum:
  n_candidates: 16
  ensemble_batch_size: 32
  ensemble_n_batches: 2

# @package _global_
# Shrinks any run to seconds: 1 epoch of 2 cycles, a few updates, 2 test rollouts
trainer:
  n_epochs: 1  # one epoch
  n_cycles: 2  # of two cycles
  n_test_rollouts: 1  # one evaluation rollout per parallel env
  progress_bar: false  # plain epoch lines, no tqdm
algo:
  n_batches: 2  # DDPG updates per cycle
  batch_size: 32  # minibatch of a DDPG update
  buffer_size: 10000  # replay capacity in transitions (small: quick to allocate)
curriculum:
  n_candidates: 16  # VDS candidate goals per proposal
  ensemble_batch_size: 32  # VDS minibatch per member per update
  ensemble_n_batches: 2  # VDS ensemble updates per cycle

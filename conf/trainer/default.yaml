# The epoch/cycle schedule and the side jobs of the training loop (src/vds_torchrl/trainers/loop.py)
defaults:
  - /schema/trainer/base@_here_  # the typed schema: TrainerConfig in src/vds_torchrl/config.py
  - _self_

n_epochs: ${env.n_epochs}  # epochs of the run (the task's default); >= 1
n_cycles: ${env.n_cycles}  # cycles per epoch (the task's default; Baselines: 50, FetchReach and mazes 10)
n_test_rollouts: 10  # evaluation rollouts per parallel env per epoch
progress_bar: true  # tqdm bar with steps/s and success
checkpoint_every: 1  # epochs between checkpoints (0: only at the end)
precision: fp32  # fp32 | bf16 | auto: bf16 autocast of the networks (weights, optimizer, normaliser, losses stay fp32)
compile: false  # torch.compile the agent's and the VDS ensemble's loss forwards (CUDA: CUDA graphs); eager if compiling fails
num_threads: null  # torch intra-op threads; null: torch's default
overlap: false  # true: a collector process steps the next cycle's episodes while this cycle updates (policy lag of one cycle)

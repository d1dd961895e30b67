env:
  name: maze_a
  id: vds_torchrl/MazeA-v0
  num_envs: 2
  workers: false
  max_episode_steps: 50
  n_cycles: 10
  n_epochs: 50
algo:
  name: ddpg
  hidden: 256
  layers: 3
  lr_actor: 0.001
  lr_critic: 0.001
  polyak: 0.95
  gamma: null
  action_l2: 1.0
  clip_return: true
  buffer_size: 1000000
  replay_memory_budget_gb: 8.0
  batch_size: 256
  n_batches: 40
  her:
    enabled: true
    replay_k: 4.0
  normalizer:
    eps: 0.01
    clip: 5.0
    clip_obs: 200.0
  exploration:
    random_eps: 0.3
    noise_eps: 0.2
curriculum:
  name: vds_light
  method: vds
  ensemble_size: 3
  n_candidates: 1000
  disagreement: identity
  ensemble_batch_size: 256
  ensemble_n_batches: 40
  ensemble_lr: 0.001
logger:
  backends:
  - csv
  project: vds_torchrl
  entity: null
  mode: offline
  group: null
  tags: []
trainer:
  n_epochs: 30
  n_cycles: ${env.n_cycles}
  n_test_rollouts: 10
  progress_bar: false
  checkpoint_every: 1
  precision: bf16
  num_threads: null
viz:
  every: 0
  grid: 41
seed: 0
device: auto
resume: null

env:
  name: fetch_push
  id: FetchPush-v4
  num_envs: 2
  workers: false
  max_episode_steps: 50
  n_cycles: 50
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
  batch_draw: per_cycle
  layer_norm: false
  activation: relu
  init: xavier
  target_update_every: 0
  warmup_steps: 0
  random_steps: 0
  her:
    enabled: true
    replay_k: 4.0
    actual_k: 0.0
    future_warm_up: 0
  normalizer:
    eps: 0.01
    clip: 5.0
    clip_obs: 200.0
    source: her_samples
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
  random_ratio: 0.2
  bootstrap_episodes: 250
  fit_every: 250
  fit_window: 250
  gmm_min_components: 2
  gmm_max_components: 10
  absolute_lp: false
  region_max_points: 200
  region_split_attempts: 50
  region_min_fraction: 0.1667
  goid_low: 0.1
  goid_high: 0.9
  gan_rollouts_per_goal: 2
  gan_p_old: 0.2
  gan_goal_noise: 0.05
  gan_update_size: 100
  gan_iterations: 200
  gan_noise_dim: 4
  gan_hidden: 256
  gan_lr: 0.001
  kde_bandwidth: 0.1
  kde_refit_every: 10
  kde_samples: 10000
  cutoff_init: -3.0
  cutoff_step: 1.0
  cutoff_success_low: 0.3
  cutoff_success_high: 0.7
  omega_bias: -3.0
  omega_dg_samples: 1000
logger:
  backends:
  - csv
  project: vds_torchrl
  entity: null
  mode: offline
  group: paper_fetch-${env.name}-${curriculum.name}
  tags:
  - paper_fetch
trainer:
  n_epochs: 60
  n_cycles: ${env.n_cycles}
  n_test_rollouts: 10
  progress_bar: false
  checkpoint_every: 1
  precision: bf16
  compile: false
  num_threads: 1
  overlap: true
viz:
  every: 0
  grid: 41
seed: 3
device: auto
resume: auto

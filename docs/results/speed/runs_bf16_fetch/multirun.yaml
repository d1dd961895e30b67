hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${env.name}_${hydra:runtime.choices.curriculum}_seed${seed}
  sweep:
    dir: docs/results/speed/runs_bf16_fetch
    subdir: ${env.name}/${hydra:runtime.choices.curriculum}/seed=${seed}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      env: fetch_reach,fetch_push,fetch_pick_and_place,fetch_slide
      curriculum: vds,uniform
      seed: range(0,5)
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.sweep.dir=docs/results/speed/runs_bf16_fetch
    - hydra.mode=MULTIRUN
    task:
    - env=fetch_push
    - curriculum=vds_light
    - seed=0
    - experiment=paper_fetch
    - trainer.n_epochs=60
    - viz.every=0
    - trainer.precision=bf16
    - resume=auto
    - trainer.progress_bar=false
  job:
    name: cli
    chdir: false
    override_dirname: curriculum=vds_light,env=fetch_push,experiment=paper_fetch,resume=auto,seed=0,trainer.n_epochs=60,trainer.precision=bf16,trainer.progress_bar=false,viz.every=0
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/speedruns
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/speedruns/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      debug: null
      experiment: paper_fetch
      viz: default
      trainer: default
      logger: csv
      curriculum: vds_light
      algo: ddpg_her
      env: fetch_push
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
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
  num_threads: null
  overlap: false
viz:
  every: 0
  grid: 41
seed: 0
device: auto
resume: auto

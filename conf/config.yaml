# Entry config of vds-train. Pick components by group: env=, algo=, curriculum=, logger=.
defaults:
  - config_schema
  - env: fetch_reach
  - algo: ddpg_her
  - curriculum: uniform
  - logger: csv
  - _self_  # before debug/experiment, so those can override seed, device and hydra.* too
  - debug: null
  - experiment: null

seed: 0
device: auto

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${env.name}_${hydra:runtime.choices.curriculum}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${env.name}/${hydra:runtime.choices.curriculum}/seed=${seed}
  job:
    chdir: false

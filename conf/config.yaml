# Entry config of vds-train. Pick components by group: env=, algo=, curriculum=, logger=, trainer=, viz=.
defaults:
  - config_schema  # the typed schema: Config in src/vds_torchrl/config.py
  - env: fetch_reach  # the task (conf/env/)
  - algo: ddpg_her  # DDPG + HER, Baselines hyper-parameters (conf/algo/)
  - curriculum: uniform  # the HER baseline's goals; vds | vds_light for VDS (conf/curriculum/)
  - logger: csv  # metrics.jsonl + CSV files; wandb | none (conf/logger/)
  - trainer: default  # the epoch/cycle schedule (conf/trainer/)
  - viz: default  # goal-space figures, off by default (conf/viz/)
  - _self_  # before experiment/debug, so those can override seed, device and hydra.* too
  - experiment: null  # a paper figure or ablation sweep (conf/experiment/)
  - debug: null  # debug=smoke shrinks a run to seconds (conf/debug/), an experiment's too: it comes last

seed: 0  # seeds torch, numpy, python and the envs (>= 0)
device: auto  # auto (CUDA when present) | cpu | cuda
resume: null  # run folder or checkpoint to continue; auto: this run folder's checkpoint if any

hydra:
  run:  # the folder of a single run
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${env.name}_${hydra:runtime.choices.curriculum}_seed${seed}
  sweep:  # the folders of a -m sweep: one subdir per run
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${env.name}/${hydra:runtime.choices.curriculum}/seed=${seed}
  job:
    chdir: false  # runs keep the launch directory as their working directory

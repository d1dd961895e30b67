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
  help:  # what vds-train --help prints around Hydra's list of groups and the composed config
    app_name: vds-train  # the command's name (Hydra's default is the module's, cli)
    header: "vds-train: goal-conditioned DDPG+HER (TD3, SAC) with goal curricula (VDS, ALP-GMM, Covar-GMM, RIAC, GoalGAN, MEGA, OMEGA). Pick components with group=choice; the schema/* groups are the typed schemas behind them, not choices.\n"  # first lines
    footer: "Every key: vds-train --cfg job. Sweeps: vds-train -m ... (docs/sweeps.md). Hydra's own flags: vds-train --hydra-help.\n"  # last line

# Local files only: metrics.jsonl and torchrl's CSVLogger files (<run>/csv/scalars/<key>.csv)
defaults:
  - /schema/logger/base@_here_  # the typed schema: LoggerConfig in src/vds_torchrl/config.py
  - _self_

backends: [csv]  # torchrl loggers besides metrics.jsonl; logger.backends=[csv,wandb] adds wandb

# wandb, offline by default (no account, no network); logger.mode=online syncs
defaults:
  - /schema/logger/base@_here_  # the typed schema: LoggerConfig in src/vds_torchrl/config.py
  - _self_

backends: [wandb]  # torchrl loggers besides metrics.jsonl; logger.backends=[csv,wandb] adds the CSV files
project: vds_torchrl  # wandb project
mode: offline  # offline | online (falls back to offline if wandb cannot go online) | disabled

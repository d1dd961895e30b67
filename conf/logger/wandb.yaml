# wandb, offline by default (no account, no network); logger.mode=online syncs
defaults:
  - logger_schema
  - _self_

backend: wandb
project: vds_torchrl
mode: offline

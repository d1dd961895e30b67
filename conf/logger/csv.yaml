# Local files only: metrics.jsonl and torchrl's CSVLogger files (<run>/csv/scalars/<key>.csv)
defaults:
  - logger_schema
  - _self_

backends: [csv]  # torchrl loggers besides metrics.jsonl; logger.backends=[csv,wandb] adds wandb

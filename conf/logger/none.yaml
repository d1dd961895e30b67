# Only metrics.jsonl in the run folder
defaults:
  - /schema/logger/base@_here_  # the typed schema: LoggerConfig in src/vds_torchrl/config.py
  - _self_

backends: []  # no torchrl logger: metrics.jsonl (always written) is the whole record

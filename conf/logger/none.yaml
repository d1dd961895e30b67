# Only metrics.jsonl in the run folder
defaults:
  - logger_schema
  - _self_

backends: []  # no torchrl logger: metrics.jsonl (always written) is the whole record

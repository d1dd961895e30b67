# Only metrics.jsonl in the run folder
defaults:
  - logger_schema
  - _self_

backend: none

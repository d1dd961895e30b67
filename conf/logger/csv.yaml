# Local files only: metrics.jsonl and metrics.csv in the run folder
defaults:
  - logger_schema
  - _self_

backend: csv

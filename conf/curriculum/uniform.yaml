# HER baseline: every training goal comes from the env's own uniform goal distribution
defaults:
  - curriculum_schema
  - _self_

name: uniform

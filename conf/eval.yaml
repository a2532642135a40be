defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - logger: csv
  - dataset: synthetic_nuscenes
  - profile: quick
  - _self_

task_name: eval
seed: 0
ckpt_path: null

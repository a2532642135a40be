# The main job: RendBEV (no BEV labels) on the embedded synthetic world.
defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - logger: csv
  - dataset: synthetic_nuscenes
  - profile: quick
  - _self_

task_name: train
seed: 0

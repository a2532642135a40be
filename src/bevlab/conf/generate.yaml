# python -m bevlab.world.generate [dataset=synthetic_vssim] [profile=smoke] [root=DIR] [workers=2]
defaults:
  - paths: default
  - dataset: synthetic_nuscenes
  - profile: quick
  - _self_

task_name: generate
root: null          # null: the cache folder keyed by the dataset spec hash
workers: 2
splits: null        # null: every split of the spec
hydra:
  run:
    dir: ${paths.output_dir}/generate/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null

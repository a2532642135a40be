# python -m bevlab.world.export_vssim [out=DIR] [profile=smoke] [viewpoints=[...]] [tags=old]
defaults:
  - paths: default
  - dataset: synthetic_vssim
  - profile: quick
  - _self_

task_name: export_vssim
out: ${paths.data_dir}/vssim      # what dataset=vssim reads by default
viewpoints: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5, vssim_pitch_m10,
             vssim_pitch_m5, vssim_pitch_p5, vssim_pitch_p10]
tags: new                          # CARLA semantic tags: new (>= 0.9.14) | old
workers: 2
hydra:
  run:
    dir: ${paths.output_dir}/export_vssim/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null

# @package _global_
# Tables 4.3/4.4: Simple-BEV trained (supervised) on a mix of four viewpoints (one per
# sequence), tested on the seen ones (4.3) and on the unseen pitched ones (4.4).
defaults:
  - override /dataset: vssim
  - override /model: simple_bev

experiment: vssim_mix
mode: supervised
model:
  view_transformer:
    frame: camera      # the original Simple-BEV: a camera-aligned voxel grid (the thesis' setting)
dataset:
  world:
    rig: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5]
eval:
  viewpoints: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5, vssim_pitch_m10,
               vssim_pitch_m5, vssim_pitch_p5, vssim_pitch_p10]

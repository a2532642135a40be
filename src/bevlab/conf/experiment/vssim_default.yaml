# @package _global_
# Table 4.2: Simple-BEV trained (supervised) on the Default viewpoint, tested on all 8.
defaults:
  - override /dataset: vssim
  - override /model: simple_bev

experiment: vssim_default
mode: supervised
model:
  view_transformer:
    frame: camera      # the original Simple-BEV: a camera-aligned voxel grid (the thesis' setting)
dataset:
  world:
    rig: vssim_default
eval:
  viewpoints: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5, vssim_pitch_m10,
               vssim_pitch_m5, vssim_pitch_p5, vssim_pitch_p10]

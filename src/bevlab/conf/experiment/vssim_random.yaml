# @package _global_
# bevlab, beyond the thesis (viewpoint robustness): Simple-BEV with gravity-aligned lifting
# trained (supervised) on a random camera rig per sequence (heights, lateral offsets,
# roll, pitch and yaw drawn uniformly), tested on the 8 VS-Sim viewpoints and on 4 rigs
# held out from every training setting.
defaults:
  - override /dataset: vssim
  - override /model: simple_bev

experiment: vssim_random
mode: supervised
model:
  view_transformer:
    frame: gravity
dataset:
  world:
    rig_sampler:
      base: vssim_default
      height: [1.1, 1.9]
      lateral: [-0.5, 0.5]
      roll: [-5.0, 5.0]
      pitch: [-10.0, 10.0]
      yaw: [-5.0, 5.0]
eval:
  viewpoints: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5, vssim_pitch_m10,
               vssim_pitch_m5, vssim_pitch_p5, vssim_pitch_p10, heldout_yaw_p10,
               heldout_yaw_m10, heldout_height_p08, heldout_pitch_p7]

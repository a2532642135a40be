# @package _global_
# Table 3.11: rotation noise sigma 2.5 degrees per axis per target frame.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye
  - override /ablation/pose_noise: rot_2.5

experiment: pose_rot_2.5
mode: rendbev

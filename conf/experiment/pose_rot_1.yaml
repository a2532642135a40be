# @package _global_
# Table 3.11: rotation noise sigma 1 degrees per axis per target frame.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye
  - override /ablation/pose_noise: rot_1

experiment: pose_rot_1
mode: rendbev

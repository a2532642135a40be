# @package _global_
# Table 3.11: translation noise sigma 0.1 m plus rotation noise sigma 1 degree per axis,
# per target frame.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/pose_noise: trans_0.1_rot_1

experiment: pose_trans_0.1_rot_1
mode: rendbev

# @package _global_
# Table 3.11: translation noise sigma 0.5 m plus rotation noise sigma 2.5 degrees per axis,
# per target frame.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/pose_noise: trans_0.5_rot_2.5

experiment: pose_trans_0.5_rot_2.5
mode: rendbev

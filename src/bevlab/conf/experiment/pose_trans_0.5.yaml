# @package _global_
# Table 3.11: translation noise sigma 0.5 m per target frame.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/pose_noise: trans_0.5

experiment: pose_trans_0.5
mode: rendbev

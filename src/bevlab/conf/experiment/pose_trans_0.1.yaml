# @package _global_
# Table 3.11: translation noise sigma 0.1 m per target frame.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/pose_noise: trans_0.1

experiment: pose_trans_0.1
mode: rendbev

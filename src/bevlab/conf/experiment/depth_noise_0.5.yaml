# @package _global_
# Table 3.10: large depth model plus additive Gaussian noise, sigma 0.5 m.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: depth_noise_0.5
mode: rendbev
ablation:
  targets:
    depth_noise: 0.5

# @package _global_
# Table 3.10: depth from the small depth model (emulated Metric3D v2 small).
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: depth_small
mode: rendbev
dataset:
  world:
    depth_model: small

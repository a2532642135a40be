# @package _global_
# Table 3.10: depth from the large depth model (emulated Metric3D v2 large).
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: depth_large
mode: rendbev
dataset:
  world:
    depth_model: large

# @package _global_
# Table 3.2: KITTI-360, no BEV labels (RendBEV with depth-based rendering).
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: kitti360_rendbev
mode: rendbev

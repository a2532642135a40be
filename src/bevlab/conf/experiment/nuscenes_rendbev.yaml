# @package _global_
# Table 3.1: nuScenes, no BEV labels (RendBEV with depth-based rendering).
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: nuscenes_rendbev
mode: rendbev

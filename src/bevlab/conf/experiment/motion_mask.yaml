# @package _global_
# Beyond the thesis (moving objects): RendBEV on the moving world with dynamic-class
# masking: classes that move are supervised on the reference frame only (conf/motion/mask.yaml).
defaults:
  - /motion: mask
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_mask
mode: rendbev

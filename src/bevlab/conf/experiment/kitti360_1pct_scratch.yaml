# @package _global_
# Table 3.7: supervised from scratch on 1 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: kitti360_1pct_scratch
mode: supervised
ablation:
  label_fraction: 0.01

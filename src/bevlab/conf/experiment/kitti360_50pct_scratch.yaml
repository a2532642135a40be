# @package _global_
# Table 3.7: supervised from scratch on 50 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: kitti360_50pct_scratch
mode: supervised
ablation:
  label_fraction: 0.5

# @package _global_
# Table 3.6: supervised from scratch on 10 % of the BEV labels.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: nuscenes_10pct_scratch
mode: supervised
ablation:
  label_fraction: 0.1

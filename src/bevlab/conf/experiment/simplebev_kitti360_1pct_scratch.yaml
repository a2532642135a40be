# @package _global_
# Table 3.9: Simple-BEV from scratch on 1 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: simple_bev

experiment: simplebev_kitti360_1pct_scratch
mode: supervised
ablation:
  label_fraction: 0.01

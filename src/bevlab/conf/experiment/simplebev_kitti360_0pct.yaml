# @package _global_
# Table 3.9: Simple-BEV trained with RendBEV only (0 % BEV labels).
defaults:
  - override /dataset: kitti360
  - override /model: simple_bev

experiment: simplebev_kitti360_0pct
mode: rendbev

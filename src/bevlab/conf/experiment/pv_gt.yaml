# @package _global_
# Table 3.12: ground-truth PV semantics as rendering targets.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: pv_gt
mode: rendbev
ablation:
  targets:
    pv_source: gt

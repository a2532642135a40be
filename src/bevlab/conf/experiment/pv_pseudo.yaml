# @package _global_
# Table 3.12: PV pseudolabels (emulated segmenter) as rendering targets.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: pv_pseudo
mode: rendbev
ablation:
  targets:
    pv_source: pseudo

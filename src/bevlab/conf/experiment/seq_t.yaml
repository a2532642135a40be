# @package _global_
# Table 3.8 (sequence ablation): t' = t.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/offsets: t

experiment: seq_t
mode: rendbev

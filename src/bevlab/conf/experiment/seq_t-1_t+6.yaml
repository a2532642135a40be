# @package _global_
# Table 3.8 (sequence ablation): t' in t-1..t+6.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/offsets: t-1_t+6

experiment: seq_t-1_t+6
mode: rendbev

# @package _global_
# Table 3.8 (sequence ablation): t' in t-1..t+1.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye
  - override /ablation/offsets: t-1_t+1

experiment: seq_t-1_t+1
mode: rendbev

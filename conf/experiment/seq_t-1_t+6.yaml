# @package _global_
# Table 3.8 (sequence ablation): t' in t-1..t+6.
defaults:
  - override /dataset: kitti360

experiment: seq_t-1_t+6
mode: rendbev
ablation:
  targets:
    offsets: [-1, 0, 1, 2, 3, 4, 5, 6]

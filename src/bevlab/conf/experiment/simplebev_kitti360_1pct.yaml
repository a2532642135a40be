# @package _global_
# Table 3.9: Simple-BEV, RendBEV pretraining then 1 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: simple_bev

experiment: simplebev_kitti360_1pct
stages:                # pretraining is found by its stable run directory and reused
  pretrain: {mode: rendbev}
  finetune: {mode: finetune, ablation.label_fraction: 0.01}
pretrained_ckpt: null  # or a RendBEV checkpoint to skip the pretraining stage

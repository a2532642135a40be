# @package _global_
# Tables 3.5/3.7: RendBEV pretraining, then fine-tuning on 10 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye

experiment: kitti360_10pct
stages:                # pretraining is found by its stable run directory and reused
  pretrain: {mode: rendbev}
  finetune: {mode: finetune, ablation.label_fraction: 0.1}
pretrained_ckpt: null  # or a RendBEV checkpoint to skip the pretraining stage

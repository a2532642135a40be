# @package _global_
# Tables 3.4/3.6: RendBEV pretraining, then fine-tuning on 5 % of the BEV labels.
defaults:
  - override /dataset: nuscenes
  - override /model: skyeye

experiment: nuscenes_5pct
stages:                # pretraining is found by its stable run directory and reused
  pretrain: {mode: rendbev}
  finetune: {mode: finetune, ablation.label_fraction: 0.05}
pretrained_ckpt: null  # or a RendBEV checkpoint to skip the pretraining stage

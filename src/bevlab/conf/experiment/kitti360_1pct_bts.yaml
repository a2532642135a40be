# @package _global_
# Tables 3.2/3.5/3.7 "RendBEV (BtS)": a density field trained on the videos, RendBEV
# pretraining with volumetric rendering through it, then fine-tuning on 1 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: skyeye
  - override /renderer: volumetric_field

experiment: kitti360_1pct_bts
stages:                # the field and the pretraining are found by their stable directories
  field: {mode: density, ablation.targets.offsets: [-1, 0, 1], optim.optimizer.lr: 5e-4}
  pretrain: {mode: rendbev}
  finetune: {mode: finetune, ablation.label_fraction: 0.01}
pretrained_ckpt: null  # or a RendBEV checkpoint to skip the field and pretraining stages

# @package _global_
# Table 3.9: Simple-BEV, RendBEV pretraining with volumetric rendering through a density
# field (as the thesis: BtS), then fine-tuning on 1 % of the BEV labels.
defaults:
  - override /dataset: kitti360
  - override /model: simple_bev
  - override /renderer: volumetric_field

experiment: simplebev_kitti360_1pct_bts
stages:                # the field and the pretraining are found by their stable directories
  field: {mode: density, ablation.targets.offsets: [-1, 0, 1], optim.optimizer.lr: 5e-4}
  pretrain: {mode: rendbev}
  finetune: {mode: finetune, ablation.label_fraction: 0.01}
pretrained_ckpt: null  # or a RendBEV checkpoint to skip the field and pretraining stages

# @package _global_
# Table 3.9: Simple-BEV trained with RendBEV only (0 % BEV labels), volumetric rendering
# through a density field trained on the same videos first (as the thesis: BtS).
defaults:
  - override /dataset: kitti360
  - override /model: simple_bev
  - override /renderer: volumetric_field

experiment: simplebev_kitti360_0pct_bts
stages:
  field: {mode: density, ablation.targets.offsets: [-1, 0, 1], optim.optimizer.lr: 5e-4}
  pretrain: {mode: rendbev}
pretrained_ckpt: null

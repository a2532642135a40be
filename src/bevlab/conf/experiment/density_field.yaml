# @package _global_
# The density field of RendBEV (BtS), self-supervised on the dataset's videos (no labels):
# each reference frame is reconstructed from t-1 and t+1 at the depth the field renders.
# Evaluated as depth (AbsRel, RMSE, delta < 1.25) against the reference frames' depth of val.
defaults:
  - /field: bts
  - override /dataset: kitti360
  - override /ablation/offsets: t-1_t+1

experiment: density_field
mode: density
optim:
  optimizer:
    lr: 5e-4

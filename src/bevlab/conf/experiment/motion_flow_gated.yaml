# @package _global_
# Beyond the thesis (moving objects): RendBEV on the moving world with a BEV flow head
# gated by the predicted dynamic-class probability (conf/motion/flow_gated.yaml).
defaults:
  - /motion: flow_gated
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_flow_gated
mode: rendbev

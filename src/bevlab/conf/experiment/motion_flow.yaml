# @package _global_
# Beyond the thesis (moving objects): RendBEV on the moving world with a BEV flow head
# learned through the rendering loss (conf/motion/flow.yaml).
defaults:
  - /motion: flow
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_flow
mode: rendbev

# @package _global_
# Beyond the thesis (class weights that match what is scored): RendBEV as motion_plain
# with the balanced BCE's pos_weight counted on the target pixels that render into the BEV
# grid instead of every PV pixel (loss.count_on=rendered).
defaults:
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: rendbev_plus_rendered_weights
mode: rendbev
loss:
  count_on: rendered

# @package _global_
# Beyond the thesis (moving objects), the upper reference: plain RendBEV on the same towns
# with every object standing still (the static scene RendBEV assumes).
defaults:
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_static
mode: rendbev
dataset:
  world:
    world:
      objects:
        moving: false

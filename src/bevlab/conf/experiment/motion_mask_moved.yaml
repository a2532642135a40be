# @package _global_
# Beyond the thesis (moving objects): RendBEV on the moving world with dynamic-class
# masking of the objects that moved only (conf/motion/mask_moved.yaml); the world also
# writes the speed of what each pixel sees (dataset.world.speed), its other files unchanged.
defaults:
  - /motion: mask_moved
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_mask_moved
mode: rendbev
dataset:
  world:
    speed: true

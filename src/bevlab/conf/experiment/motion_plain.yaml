# @package _global_
# Beyond the thesis (moving objects): plain RendBEV on the nuScenes-like world with moving
# traffic and pedestrians (the world's default), SkyEye-style network.
defaults:
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye

experiment: motion_plain
mode: rendbev

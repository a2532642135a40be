# @package _global_
# Beyond the thesis (object-aware rendering): RendBEV as motion_plain (the nuScenes-like
# world, SkyEye-style network) with object pixels rendered over the segment of their
# class' width behind their surface point, the max of 4 points (renderer=depth_objects;
# chosen by the supervision audit before any training, docs/recipes.md).
defaults:
  - override /dataset: synthetic_nuscenes
  - override /model: skyeye
  - override /renderer: depth_objects

experiment: rendbev_plus_objects
mode: rendbev

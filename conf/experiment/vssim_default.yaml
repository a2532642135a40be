# @package _global_
# Table 4.2: Simple-BEV trained (supervised) on the Default viewpoint.
defaults:
  - override /dataset: vssim

experiment: vssim_default
mode: supervised
dataset:
  world:
    rig: vssim_default

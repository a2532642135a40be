# @package _global_
# Volumetric rendering with the synthetic world's exact occupancy as the density (what a
# perfect density field would give; synthetic datasets only). Generates the occupancy.
renderer:
  _target_: bevlab.render.VolumetricRenderer
  density:
    _target_: bevlab.render.WorldOccupancy
    sigma: 1e4
  samples: 32
  near: 1.0
  far: 60.0
  output: logits
dataset:
  world:
    occupancy: true

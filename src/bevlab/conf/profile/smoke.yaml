# @package _global_
# Seconds: tiny images and datasets, a few steps. For tests and CI.
profile:
  name: smoke
dataset:
  world:
    width: 64
    height: 32
    frames: 4
    splits:
      train: {towns: 1, sequences_per_town: 2}
      val: {towns: 1, sequences_per_town: 1}
      test: {towns: 1, sequences_per_town: 1}
trainer:
  max_steps: 4
  ckpt_every: 2
  curve_every: 2
  progress_bar: false
loss:
  compile: false      # compiling costs seconds a run: tests run eager
data:
  batch_size: 2
  num_workers: 0
  max_val_samples: 4
  curve_samples: 2
net:
  image_channels: 16
  voxel_channels: 8
  bev_width: 16
  backbone: resnet18
  out_indices: [1, 2, 3]

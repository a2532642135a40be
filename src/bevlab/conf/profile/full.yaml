# @package _global_
# The thesis' sizes, for a GPU: larger images and datasets, long schedules.
profile:
  name: full
dataset:
  world:
    width: 448
    height: 252
    frames: 20
    splits:
      train: {towns: 200, sequences_per_town: 6}
      val: {towns: 20, sequences_per_town: 5}
      test: {towns: 20, sequences_per_town: 5}
net:                # the papers' widths (Simple-BEV: 128 image channels, ResNet-18 decoder)
  image_channels: 128
  voxel_channels: 64
  bev_width: 64
data:
  batch_size: 8
  num_workers: 8
  max_val_samples: null

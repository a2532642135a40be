# @package _global_
# CPU minutes: the dataset sizes of dataset/*.yaml, a short schedule.
profile:
  name: quick
trainer:
  max_steps: 500
net:                # network widths, read by every model config
  image_channels: 64
  voxel_channels: 16
  bev_width: 32     # a quarter of the decoder FLOPs of 64: the decoder dominates a CPU step
model:
  encoder:          # CPU-sized: ResNet-18, and stride 4 for the small images of this profile
    backbone: resnet18
    out_indices: [1, 2, 3]

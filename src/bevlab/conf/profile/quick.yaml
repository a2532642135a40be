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
  backbone: resnet18          # CPU-sized: ResNet-18, and stride 4 for the small images of
  out_indices: [1, 2, 3]      # this profile (the BEVNetwork configs' encoder reads them)

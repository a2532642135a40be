# @package _global_
# CPU minutes: the dataset sizes of dataset/*.yaml, a short schedule.
profile:
  name: quick
trainer:
  max_steps: 500
model:
  bev_width: 32     # a quarter of the decoder FLOPs of 64: the decoder dominates a CPU step

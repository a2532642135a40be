# @package _global_
# Issue 38's recipe: gradient norm clipping at 5 (Simple-BEV's training script clips the
# gradient norm at 5), through Lightning's Trainer argument.
trainer:
  gradient_clip_val: 5

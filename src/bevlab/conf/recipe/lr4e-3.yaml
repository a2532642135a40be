# @package _global_
# Issue 38's one learning-rate probe: twice the default AdamW rate (2e-3 -> 4e-3).
optim:
  optimizer:
    lr: 4e-3

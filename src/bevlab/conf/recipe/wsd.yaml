# @package _global_
# Issue 38's recipe: warm-up / constant / cool-down (Hägele et al. 2024; bevlab.lit.schedule.
# warmup_stable_decay) with its 5 % warm-up and 20 % (1 - sqrt) cool-down, instead of cosine.
optim:
  scheduler:
    _target_: bevlab.lit.schedule.warmup_stable_decay
    warmup_fraction: 0.05
    decay_fraction: 0.2

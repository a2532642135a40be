# @package _global_
# Issue 38's recipe: an EMA of the weights (callbacks=ema), evaluated in place of the raw
# weights; the raw weights train as in the plain run, so plain vs ema is a paired pair.
defaults:
  - override /callbacks: ema

# @package _global_
# Issue 38's recipe: warm-up over 5 % of the steps instead of 10 % (the issue's "about 5 %";
# no published fact for this job: a choice to measure).
optim:
  scheduler:
    warmup_fraction: 0.05

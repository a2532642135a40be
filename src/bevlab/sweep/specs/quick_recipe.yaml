# Issue 38's recipe screening: each variant of conf/recipe (one change against the plain
# recipe: 5 % warm-up, gradient clipping at 5, the learning-rate probe 4e-3, the WSD
# schedule, an EMA of the weights) on the cheapest candidate network at two budgets and 2
# seeds, each run on its own schedule. A variant minus plain is a paired comparison of runs
# on the same val sequences (bevlab.report.ladder; `+recipe=plain` is the run without it).
experiment: null
overrides: [profile=quick, +net=c1x1_sum_ch32]
params:
  +recipe: {type: categorical, choices: [plain, warmup5, clip5, lr4e-3, wsd, ema]}
  trainer.max_steps: {type: categorical, choices: [500, 1000]}
  seed: {type: categorical, choices: [0, 1]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

# @package _global_
# The WSD recipe (recipe/wsd.yaml) with its warm-up set in steps, not as a fraction of the
# budget: the run is then the same at every budget until its cool-down, so one long run
# yields the shorter budgets' runs by branching cool-downs (trainer.branches,
# bevlab.jobs.branches), e.g. a whole budget ladder from one run a seed:
#   bevlab-train +recipe=wsd_steps trainer.max_steps=4000 'trainer.branches=[500,1000,2000]'
optim:
  scheduler:
    _target_: bevlab.lit.schedule.warmup_stable_decay
    warmup_steps: 50     # 5 % of the quick job's 1000 steps (no fact: a choice; Hägele et al. keep it fixed across budgets)
    decay_fraction: 0.2

# python -m bevlab.audit [overrides]: the supervision audit of the training config that
# the same overrides give src/train.py (conf/train.yaml), on samples of an evaluation split.
defaults:
  - train
  - _self_

task_name: audit
loss:
  compile: false        # a few hundred loss evaluations: compiling costs more than it saves
audit:
  name: null            # reports/audit/<name>/; null: <dataset>-<experiment>-<profile>
  split: val
  samples: 96           # reference frames, evenly spread over the split
  batch_size: 8
  near_far_m: null      # the near / far boundary (m ahead); null: the middle of the grid
  optimum_samples: 16   # the loss optimum's free logits: samples, Adam steps, learning rate
  optimum_steps: 60
  optimum_lr: 0.1
  progress: true

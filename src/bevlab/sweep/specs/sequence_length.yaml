# Table 3.8: how many target frames RendBEV renders into (t' = t, t-1..t+1, t-1..t+6).
# The thesis runs it on nuScenes; use `dataset=nuscenes` where the real data is there.
experiment: null                 # the default RendBEV job (src/train.py with no +experiment)
overrides: [dataset=synthetic_nuscenes]
params:
  ablation/offsets: {type: categorical, choices: [t, t-1_t+1, t-1_t+6]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}             # every row of the table is wanted

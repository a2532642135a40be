# Table 3.12: PV supervision from ground-truth PV semantics or from pseudolabels.
experiment: null
overrides: [dataset=synthetic_kitti360]
params:
  ablation.targets.pv_source: {type: categorical, choices: [gt, pseudo]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

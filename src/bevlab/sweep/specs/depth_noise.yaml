# Table 3.10: depth model (large / small) and additive Gaussian depth noise (m).
experiment: null
overrides: [dataset=synthetic_nuscenes]
params:
  dataset.world.depth_model: {type: categorical, choices: [large, small]}
  ablation.targets.depth_noise: {type: categorical, choices: [0.0, 0.5]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

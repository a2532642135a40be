# Table 3.11: Gaussian noise on the pose of every target frame (independent per frame).
experiment: null
overrides: [dataset=synthetic_nuscenes]
params:
  ablation/pose_noise: {type: categorical, choices: [none, trans_0.1, trans_0.5, trans_0.1_rot_1, trans_0.5_rot_2.5]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

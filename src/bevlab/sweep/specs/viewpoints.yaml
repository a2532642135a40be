# Chapter 4: Simple-BEV trained (supervised) on each VS-Sim viewpoint, evaluated on it.
experiment: vssim_default
overrides: [dataset=synthetic_vssim]
params:
  dataset.world.rig:
    type: categorical
    choices: [vssim_default, vssim_bottom, vssim_top_left, vssim_roll_p5, vssim_pitch_m10,
              vssim_pitch_m5, vssim_pitch_p5, vssim_pitch_p10]
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

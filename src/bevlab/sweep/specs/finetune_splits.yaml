# Tables 3.4/3.6: RendBEV pretraining (run once, shared) then fine-tuning on 5-40 % of the
# BEV labels, against training from scratch on the same labels.
experiment: null
overrides: [dataset=synthetic_nuscenes]
params:
  +experiment:
    type: categorical
    choices: [nuscenes_5pct, nuscenes_10pct, nuscenes_20pct, nuscenes_40pct,
              nuscenes_5pct_scratch, nuscenes_10pct_scratch, nuscenes_20pct_scratch,
              nuscenes_40pct_scratch]
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: grid}
pruner: {name: none}

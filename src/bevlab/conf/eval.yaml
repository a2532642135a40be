# python src/eval.py ckpt_path=... | model=ipm | model=depth_unprojection
defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - dataset: synthetic_nuscenes
  - model: simple_bev
  - ablation: default
  - ablation/offsets: t-1_t+6
  - ablation/pose_noise: none
  - _self_
  - profile: quick        # after _self_: a profile overrides sizes set above

task_name: eval
experiment: eval
ckpt_path: null
split: val
seed: 0
model:
  compile: false         # torch.compile the network's forward in place (see README, Performance)
data:
  batch_size: 8
  num_workers: 1
  gen_workers: 2
  max_val_samples: null
  on_error: stop
eval:
  unproj_coarse: ${oc.select:dataset.unproj_coarse,1}   # depth unprojection's BEV: n x coarser cells

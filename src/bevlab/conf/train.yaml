# The main job: RendBEV (no BEV labels) on the embedded synthetic world.
defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - logger: csv
  - callbacks: none
  - dataset: synthetic_nuscenes
  - model: simple_bev
  - renderer: depth
  - optional loss: ${dataset}   # loss/<dataset>.yaml: the thesis loss of that dataset; another dataset: loss=<name>
  - ablation: default
  - ablation/offsets: t-1_t+6     # t' in t-1 .. t+6 (thesis default)
  - ablation/pose_noise: none
  - _self_
  - profile: quick        # after _self_: a profile overrides sizes set above

task_name: train
hydra:                   # every training run in the run store (bevlab.runs): <outputs>/runs/<run key>
  run:
    dir: ${paths.output_dir}/runs/${run_key:}
  sweep:
    dir: ${paths.output_dir}/runs
    subdir: ${run_key:}
experiment: rendbev
mode: rendbev            # rendbev | supervised | finetune
init_ckpt: null          # finetune: the checkpoint to start from
seed: 0
results_version: 1     # part of the run key: bumped, with its reason, by a code change that changes
                       # results (tests/test_golden.py says when), so no stored run is reused across it
model:
  compile: false         # torch.compile the network's forward in place (see README, Performance)
loss:
  compile: true          # torch.compile each loss term (fused elementwise kernels; see docs/performance.md)
  count_on: pv           # class weights counted on every PV pixel of the targets (the thesis) |
                         # rendered: only on the pixels the renderer puts on the BEV grid
optim:                   # partials: the task gives the parameters, and the optimiser and
  optimizer:             # trainer.max_steps (total_steps) to the scheduler
    _target_: torch.optim.AdamW
    _partial_: true
    lr: 2e-3
    weight_decay: 1e-4
  scheduler:             # 10 % linear warm-up, cosine decay to 0 at trainer.max_steps
    _target_: bevlab.lit.schedule.warmup_cosine
    _partial_: true
    warmup_fraction: 0.1
data:
  batch_size: 8
  num_workers: 1
  gen_workers: 2
  max_val_samples: null  # evaluate on the whole val split (world v2: 432 samples, for the intervals)
  curve_samples: 48      # the learning curve's val samples (spread over the split; bevlab.lit.curve)
  on_error: stop         # stop | skip: a sample with a missing or bad file is skipped and listed
eval:
  unproj_coarse: ${oc.select:dataset.unproj_coarse,1}   # depth unprojection's BEV: n x coarser cells
  viewpoints: []         # rig presets to also evaluate on (val split seen from each; Tables 4.2-4.4)

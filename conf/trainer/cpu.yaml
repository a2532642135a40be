accelerator: cpu
devices: 1
precision: 32-true
max_steps: 500
ckpt_every: 100
progress_bar: true
deterministic: true
threads: 2
keep_freed_memory: true   # reuse freed CPU memory instead of unmapping it (bevlab.allocator; speed only)
vis_every: 100
val_every_n_epochs: 0   # validation during fit (logs val/mIoU; sweeps prune on it); 0 = only after fit
strategy: auto
on_nonfinite: stop       # stop | skip (skip the batch, count it in metrics.json)

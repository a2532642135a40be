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
curve_every: 50         # learning curve: val mIoU of data.curve_samples val samples every n steps (sweeps prune on it); 0: none
strategy: auto
on_nonfinite: stop       # stop | skip (skip the batch, count it in metrics.json)
branches: []             # shorter budgets whose runs branch off this one's cool-downs (bevlab.jobs.branches; +recipe=wsd_steps)

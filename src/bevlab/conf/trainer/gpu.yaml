accelerator: gpu
devices: 1
precision: 16-mixed
max_steps: 20000
ckpt_every: 1000
progress_bar: true
deterministic: warn      # grid_sample's CUDA backward has no deterministic kernel
threads: 8
keep_freed_memory: true   # reuse freed CPU memory instead of unmapping it (bevlab.allocator; speed only)
vis_every: 1000
curve_every: 1000        # learning curve: val mIoU every n steps (bevlab.lit.curve); 0: none
strategy: auto
on_nonfinite: stop       # stop | skip (skip the batch, count it in metrics.json)
branches: []             # shorter budgets whose runs branch off this one's cool-downs (bevlab.jobs.branches; +recipe=wsd_steps)

accelerator: cpu
devices: 1
precision: 32-true
max_steps: 500
ckpt_every: 100
progress_bar: true
deterministic: true
threads: 2

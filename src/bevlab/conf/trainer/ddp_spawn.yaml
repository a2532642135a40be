# Local multi-process data parallel training (spawned workers; also on CPU for trying it,
# e.g. `trainer=ddp_spawn trainer.accelerator=cpu trainer.devices=2`).
defaults:
  - gpu
strategy: ddp_spawn
devices: -1
num_nodes: 1

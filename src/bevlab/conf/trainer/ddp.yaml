# Multi-GPU / multi-node data parallel training (Lightning DDP). Launch one process per
# GPU with torchrun or SLURM's srun (Lightning reads the ranks from the environment), e.g.
#   srun --ntasks-per-node=4 python src/train.py trainer=ddp trainer.devices=4 trainer.num_nodes=2
# Not inside a Hydra multirun: DDP re-launches sys.argv for child ranks (use ddp_spawn).
defaults:
  - gpu
strategy: ddp
devices: -1          # all GPUs of the node
num_nodes: 1

# Offline with no key (WANDB_MODE=offline is the Makefile default); online when the user has one.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: bevlab
  offline: true

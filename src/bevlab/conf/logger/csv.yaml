# Named loggers (each a _target_, saving into the run directory); several at once:
# logger=[csv,wandb,tensorboard]; none: logger=none. The resolved config is logged to each.
csv:
  _target_: lightning.pytorch.loggers.CSVLogger
  name: csv

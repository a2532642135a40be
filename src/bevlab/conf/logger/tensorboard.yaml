# TensorBoard event files under <run dir>/tensorboard (the tensorboard extra: pip install 'bevlab[tensorboard]').
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  name: tensorboard

# Tuning RendBEV: learning rate, weight decay, loss weights and ray samples of the
# volumetric renderer; TPE with median pruning on the learning curve's val/mIoU.
experiment: null
overrides:
  - renderer=volumetric_step
  - "+loss.terms.dice={term: {_target_: bevlab.losses.Dice, multilabel: ${dataset.multilabel}}, weight: 0.0}"
params:
  optim.optimizer.lr: {type: float, low: 3.0e-4, high: 1.0e-2, log: true}
  optim.optimizer.weight_decay: {type: float, low: 1.0e-6, high: 1.0e-2, log: true}
  loss.terms.bce.weight: {type: float, low: 0.5, high: 2.0}
  loss.terms.dice.weight: {type: float, low: 0.0, high: 1.0}
  renderer.samples: {type: categorical, choices: [16, 32, 64]}
objective: {metric: val/mIoU, direction: maximize}
sampler: {name: tpe, seed: 0}
pruner: {name: median, n_startup_trials: 3, n_warmup_steps: 1}
n_trials: 20

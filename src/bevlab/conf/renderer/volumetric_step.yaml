_target_: bevlab.render.VolumetricRenderer
density:
  _target_: bevlab.render.StepDensity
  sigma: 1e4
samples: 32
near: 1.0
far: 60.0
output: logits

# @package _global_
# Volumetric rendering with a trained density field (the thesis' "RendBEV (BtS)"): each ray
# of a target frame is answered by the frozen field on that target's image (so the batch
# carries the target images). The *_bts recipes train the field as their first stage and
# set its checkpoint; alone: renderer.density.checkpoint=<a mode=density run>/checkpoints/last.ckpt.
defaults:
  - /field: bts
renderer:
  _target_: bevlab.render.VolumetricRenderer
  density:
    _target_: bevlab.render.density.FieldDensity
    field: ${field.model}
    checkpoint: null
  samples: 32
  near: ${field.model.near}
  far: ${field.model.far}
  output: logits
  chunk: 32768          # rays per chunk (over all targets): bounds the field's activations
  ray_stride: 4         # every 4th pixel of every 4th row is rendered (CPU cost; 1 on a GPU)
data:
  target_images: true

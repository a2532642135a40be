# A Behind-the-Scenes-style density field (bevlab.render.density): trained by view
# synthesis with mode=density (+experiment=density_field), read frozen by
# renderer=volumetric_field. BtS itself uses a ResNet-50 encoder at full resolution:
# field.model.encoder.backbone=resnet50 for a GPU; the CPU default is ResNet-18.
model:
  _target_: bevlab.render.density.DensityField
  encoder:
    _target_: bevlab.models.backbones.ImageEncoder
    backbone: resnet18
    out_indices: [1, 2, 3]  # strides 4-16 merged FPN-style at stride 4
    out_channels: 64
    merge: sum
  hidden: 64
  layers: 2
  frequencies: 6
  near: 1.0             # metres: the disparity sampling range, and where inverse depth is normalised
  far: 60.0
samples: 32             # ray samples of the self-supervision
ray_stride: 4           # rays at every 4th pixel, depth upsampled for the photometric loss (CPU cost)
ssim_weight: 0.85
smoothness: 1e-3        # edge-aware smoothness of inverse depth
eval_range: [3.0, 50.0] # metres: where the depth error is measured (reference frames of val)

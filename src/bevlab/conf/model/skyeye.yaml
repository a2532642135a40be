# SkyEye-style (Gosala et al., CVPR 2023) network: an EfficientNet encoder with FPN-style
# merged levels, a fixed metric voxel grid sampled from the image features and weighted
# by an implicit depth distribution (softmax over depth bins), 3D convolutions, mean over
# height, a dilated residual BEV decoder and a segmentation head. BatchNorm stands in for
# InPlaceABN; no panoptic or auxiliary heads. Widths come from `net` (the profile).
_target_: bevlab.models.network.BEVNetwork
encoder:
  _target_: bevlab.models.backbones.ImageEncoder
  backbone: ${oc.select:net.backbone,efficientnet_b3}   # SkyEye: EfficientDet-D3's EfficientNet-B3
  out_indices: ${oc.select:net.out_indices,[2, 3, 4]}
  out_channels: ${net.image_channels}
  merge: sum
  pretrained: false
  weights: null
view_transformer:
  _target_: bevlab.models.depth_lifting.DepthWeightedLifting
  _partial_: true
  channels: ${net.voxel_channels}
  z_bins: ${oc.select:net.z_bins,8}                  # height bins of the voxel grid
  depth_bins: 48
  depth_range: null           # [near, far] metres; null: from the BEV grid
  conv3d_layers: ${oc.select:net.conv3d_layers,2}    # 3x3x3 refinement convolutions
  frame: gravity              # gravity | camera
  voxel_resolution: ${oc.select:dataset.voxel_resolution,null}  # m; null: the BEV cell
decoder:
  _target_: bevlab.models.decoders.ResidualDecoder
  _partial_: true
  width: ${net.bev_width}
  dilations: [1, 2, 4, 1]
head:
  _target_: bevlab.models.heads.SegmentationHead
  _partial_: true

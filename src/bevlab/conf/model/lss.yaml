# A small LSS-style (Philion & Fidler, ECCV 2020) network: EfficientNet-B0 encoder, a
# per-pixel depth distribution and context features pushed ("splat") into BEV cells by
# sum pooling, the ResNet-18 U-Net BEV decoder, a segmentation head. Widths from `net`.
_target_: bevlab.models.network.BEVNetwork
encoder:
  _target_: bevlab.models.backbones.ImageEncoder
  backbone: ${oc.select:net.backbone,efficientnet_b0}
  out_indices: ${oc.select:net.out_indices,[3, 4]}
  out_channels: ${net.image_channels}
  merge: concat
  pretrained: false
  weights: null
view_transformer:
  _target_: bevlab.models.splat_lifting.SplatLifting
  _partial_: true
  channels: ${net.voxel_channels}
  depth_bins: 48
  depth_range: null           # [near, far] metres; null: from the BEV grid
  frame: gravity              # gravity | camera
decoder:
  _target_: bevlab.models.decoders.ResNetUNetDecoder
  _partial_: true
  width: ${net.bev_width}
head:
  _target_: bevlab.models.heads.SegmentationHead
  _partial_: true

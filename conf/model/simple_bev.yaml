_target_: bevlab.models.simple_bev.SimpleBEV
backbone: resnet18
pretrained: false
weights: null             # a local backbone state_dict file (no hub here)
feat_channels: 64
z_bins: 8
lifting_frame: gravity    # gravity | camera
bev_width: 64

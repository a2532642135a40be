_target_: bevlab.models.simple_bev.SimpleBEV
backbone: resnet18
pretrained: false
weights: null             # a local backbone state_dict file (no hub here)
feat_channels: 64
z_bins: 8
lifting_frame: gravity    # gravity | camera
bev_width: 64
compress_kernel: 3        # Simple-BEV compresses the lifted volume with a 3x3 conv; 1 is 9x cheaper

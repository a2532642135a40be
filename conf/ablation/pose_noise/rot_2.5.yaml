# @package ablation.targets
# Table 3.11: rotation noise, sigma 2.5 degrees per axis per target frame.
pose_trans_sigma: 0.0
pose_rot_sigma: 2.5

# @package ablation.targets
# Table 3.11: translation noise, sigma 0.5 m per axis per target frame.
pose_trans_sigma: 0.5
pose_rot_sigma: 0.0

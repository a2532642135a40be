# @package ablation.targets
# Table 3.11: exact poses.
pose_trans_sigma: 0.0
pose_rot_sigma: 0.0

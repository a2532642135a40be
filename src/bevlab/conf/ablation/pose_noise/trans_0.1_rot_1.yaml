# @package ablation.targets
# Table 3.11: translation noise sigma 0.1 m and rotation noise sigma 1 degree per axis, per
# target frame (the thesis adds rotation noise on top of translation noise).
pose_trans_sigma: 0.1
pose_rot_sigma: 1

# @package ablation.targets
# Table 3.11: translation noise sigma 0.5 m and rotation noise sigma 2.5 degrees per axis,
# per target frame (the thesis adds rotation noise on top of translation noise).
pose_trans_sigma: 0.5
pose_rot_sigma: 2.5
